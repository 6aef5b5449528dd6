# Issue 18's check of the end-to-end baseline: 20 seeds per task on the Panda, the `noisy`
# sensor under domain randomization (the policy reads the scene camera's sensor frames; its
# skills' positions come from `rgbd`, fixed by the policy), beside the paper's end-to-end row
# (ResNet + LSTM imitation, 58 % on its YCB table). Seeds paired with eval/sac_check.yaml.
#   nesy-maniskill eval --protocol eval/e2e_check.yaml --workers 2 --out runs/e2e_check
name: e2e_check
description: >
  end-to-end (ResNet-18 + LSTM imitation of the scripted oracle) on simple_stack, deep_stack
  and clear_stack with the Panda, from the noisy sensor with domain randomization, 20 seeds
  per task.
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda]
policies:
  - {name: end-to-end, config: policies/end-to-end.yaml}
translator: rgbd
sensor: noisy
domain_randomization: true
object_set: ycb
trials: 20
seed_base: 6000
max_actions: 20
workers: 2
