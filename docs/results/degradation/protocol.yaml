name: degradation
description: 'Simple and Clear+Stack, Panda and UR5, at four sensor levels (ideal;
  noisy with domain randomization; active stereo with domain randomization; noisy
  with domain randomization at 112 px); nesy, nesy-noinfo, symbolic-threshold, pomcp,
  despot on rgbd; 30 paired seeds.

  '
tasks:
- simple_stack
- clear_stack
robots:
- panda
- ur5
policies:
- name: nesy
  label: nesy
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
- name: nesy-noinfo
  label: nesy-noinfo
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: false
    look_cost: 1.0
    max_retries: 6
    monitor: true
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.73
- name: symbolic-threshold
  label: symbolic-threshold
  settings:
    belief_memory: 0.5
    flip_checks: 8
    info_gathering: false
    look_cost: 1.0
    max_retries: 6
    monitor: false
    occluded_below: 0.5
    planner_timeout_s: 1.0
    push_cost: 2.0
    tau_plan: 0.5
- name: pomcp
  label: pomcp
  settings:
    discount: 0.95
    exploration_const: 50.0
    max_depth: 30
    model:
      closer_factor: 0.3
      failure_penalty: 10.0
      goal_reward: 100.0
      occluded_below: 0.5
      on_false_negative: 0.01
      on_false_positive: 0.01
      pick_fail: 0.006
      place_fail: 0.004
      push_fail: 0.05
      step_cost: 1.0
    particles: 1000
    seed: 0
    sims: null
    stop_at: 0.9
    time_budget_s: 1.0
- name: despot
  label: despot
  settings:
    discount: 0.95
    max_depth: 30
    model:
      closer_factor: 0.3
      failure_penalty: 10.0
      goal_reward: 100.0
      occluded_below: 0.5
      on_false_negative: 0.01
      on_false_positive: 0.01
      pick_fail: 0.006
      place_fail: 0.004
      push_fail: 0.05
      step_cost: 1.0
    particles: 1000
    pruning_constant: 0.01
    scenarios: 500
    seed: 0
    sims: null
    stop_at: 0.9
    time_budget_s: 1.0
    xi: 0.95
translator:
  name: rgbd
  settings: {}
object_set: ycb
num_objects: null
goal_template: null
trials: 30
seed_base: 8000
max_actions: 20
workers: 2
videos: []
sensor_levels:
  ideal:
    sensor: ideal
    domain_randomization: false
    camera_size: 224
  noisy:
    sensor: noisy
    domain_randomization: true
    camera_size: 224
  stereo:
    sensor: stereo
    domain_randomization: true
    camera_size: 224
  noisy-112:
    sensor: noisy
    domain_randomization: true
    camera_size: 112
