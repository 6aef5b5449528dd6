name: tuning_nesy
description: 'NeSy settings on tuning seeds 5000-5049: tau_plan 0.55-0.9 with belief
  memory, the memory-less paper loop, and one or six information actions at most (three
  shipped); Simple and Clear+Stack, Panda, rgbd on the noisy sensor at 112 px with
  domain randomization.

  '
tasks:
- simple_stack
- clear_stack
robots:
- panda
policies:
- name: nesy
  label: paper-tau0.73
  settings:
    belief_memory: 0.0
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 3
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.73
- name: nesy
  label: mem-tau0.55
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 3
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.55
- name: nesy
  label: mem-tau0.65
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 3
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.65
- name: nesy
  label: mem-tau0.73
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 3
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.73
- name: nesy
  label: mem-tau0.8
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 3
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.8
- name: nesy
  label: mem-tau0.9
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 3
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.9
- name: nesy
  label: mem-tau0.73-r1
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 1
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.73
- name: nesy
  label: mem-tau0.73-r6
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: true
    look_cost: 1.0
    max_retries: 6
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.73
translator:
  name: rgbd
  settings: {}
object_set: ycb
num_objects: null
goal_template: null
trials: 50
seed_base: 5000
max_actions: 20
workers: 2
videos: []
sensor: noisy
domain_randomization: true
camera_size: 112
