# Tuning the NeSy policy on the tuning seeds 5000-5049 only (never an evaluation seed):
# tau_plan (the paper claims 0.73; its own closed form gives 0.21), belief memory (the
# paper's loop plans on each perception alone) and the information-action limit
# (max_retries), on sensor-only perception at the level eval/realistic.yaml runs
# (rgbd, noisy sensor with domain randomization, 112 px cameras). The winner is written
# into policies/nesy.yaml; the sweep over tau_plan is also the issue's tau_plan study.
#   nesy-maniskill eval --protocol eval/tuning_nesy.yaml --workers 2 --out runs/tuning_nesy
name: tuning_nesy
description: >
  NeSy settings on tuning seeds 5000-5049: tau_plan 0.55-0.9 with belief memory, the
  memory-less paper loop, and one or six information actions at most (three shipped); Simple and Clear+Stack,
  Panda, rgbd on the noisy sensor at 112 px with domain randomization.
tasks: [simple_stack, clear_stack]
robots: [panda]
policies:
  - {name: nesy, label: paper-tau0.73, config: policies/nesy.yaml, settings: {tau_plan: 0.73, belief_memory: 0.0}}
  - {name: nesy, label: mem-tau0.55, config: policies/nesy.yaml, settings: {tau_plan: 0.55, belief_memory: 0.5}}
  - {name: nesy, label: mem-tau0.65, config: policies/nesy.yaml, settings: {tau_plan: 0.65, belief_memory: 0.5}}
  - {name: nesy, label: mem-tau0.73, config: policies/nesy.yaml, settings: {tau_plan: 0.73, belief_memory: 0.5}}
  - {name: nesy, label: mem-tau0.8, config: policies/nesy.yaml, settings: {tau_plan: 0.8, belief_memory: 0.5}}
  - {name: nesy, label: mem-tau0.9, config: policies/nesy.yaml, settings: {tau_plan: 0.9, belief_memory: 0.5}}
  - {name: nesy, label: mem-tau0.73-r1, config: policies/nesy.yaml, settings: {tau_plan: 0.73, belief_memory: 0.5, max_retries: 1}}
  - {name: nesy, label: mem-tau0.73-r6, config: policies/nesy.yaml, settings: {tau_plan: 0.73, belief_memory: 0.5, max_retries: 6}}
translator: rgbd
sensor: noisy
domain_randomization: true
camera_size: 112
object_set: ycb
trials: 50
seed_base: 5000
max_actions: 20
workers: 2
