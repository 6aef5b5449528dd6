# Issue 18's check of the learning baselines: 20 paired seeds per task on the Panda,
# sensor-only perception (`rgbd` from the `noisy` sensor under domain randomization; the
# end-to-end policy reads the scene camera's sensor frames and takes only its skills'
# object positions from `rgbd`), with `nesy` on the same seeds as the reference. Beside
# the paper's SAC row (68 / 66 / 62 % on Simple / Deep / Clear+Stack) and its end-to-end
# row (58 % on the YCB Complex Stack table).
#   nesy-maniskill eval --protocol eval/learning_check.yaml
name: learning_check
description: >
  sac (discrete SAC trained on the stacking POMDP's model), end-to-end (ResNet-18 + LSTM
  imitation of the scripted oracle) and nesy on simple_stack, deep_stack and clear_stack
  with the Panda, sensor-only perception from the noisy sensor with domain randomization,
  20 paired seeds per task.
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: sac, config: policies/sac.yaml}
  - {name: end-to-end, config: policies/end-to-end.yaml}
translator: rgbd
sensor: noisy
domain_randomization: true
object_set: ycb
trials: 20
seed_base: 6000
max_actions: 20
workers: 2
