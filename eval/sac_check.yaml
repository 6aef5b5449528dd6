# Issue 18's check of the SAC baseline: 20 seeds per task on the Panda, sensor-only
# perception (`rgbd` from the `noisy` sensor under domain randomization), beside the
# paper's SAC row (68 / 66 / 62 % on Simple / Deep / Clear+Stack).
#   nesy-maniskill eval --protocol eval/sac_check.yaml --workers 2 --out runs/sac_check
name: sac_check
description: >
  sac (discrete SAC trained on the stacking POMDP's model) on simple_stack, deep_stack and
  clear_stack with the Panda, rgbd perception from the noisy sensor with domain
  randomization, 20 seeds per task.
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda]
policies:
  - {name: sac, config: policies/sac.yaml}
translator: rgbd
sensor: noisy
domain_randomization: true
object_set: ycb
trials: 20
seed_base: 6000
max_actions: 20
workers: 2
