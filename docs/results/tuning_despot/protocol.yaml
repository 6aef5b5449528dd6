name: tuning_despot
description: 'DESPOT regularisation (0.01/0.1), depth (30/15) and On confusion (rgbd@112''s
  measured miss rate 0.4, or 0.01) on tuning seeds 5000-5049; Simple Stack, Panda,
  rgbd on the noisy sensor at 112 px with domain randomization.

  '
tasks:
- simple_stack
robots:
- panda
policies:
- name: despot
  label: l0.01-d30
  settings:
    discount: 0.95
    max_depth: 30
    model:
      closer_factor: 0.3
      failure_penalty: 10.0
      goal_reward: 100.0
      occluded_below: 0.5
      on_false_negative: 0.4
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
- name: despot
  label: l0.1-d30
  settings:
    discount: 0.95
    max_depth: 30
    model:
      closer_factor: 0.3
      failure_penalty: 10.0
      goal_reward: 100.0
      occluded_below: 0.5
      on_false_negative: 0.4
      on_false_positive: 0.01
      pick_fail: 0.006
      place_fail: 0.004
      push_fail: 0.05
      step_cost: 1.0
    particles: 1000
    pruning_constant: 0.1
    scenarios: 500
    seed: 0
    sims: null
    stop_at: 0.9
    time_budget_s: 1.0
    xi: 0.95
- name: despot
  label: l0.01-d15
  settings:
    discount: 0.95
    max_depth: 15
    model:
      closer_factor: 0.3
      failure_penalty: 10.0
      goal_reward: 100.0
      occluded_below: 0.5
      on_false_negative: 0.4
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
- name: despot
  label: l0.01-d30-fn0.01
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
trials: 50
seed_base: 5000
max_actions: 20
workers: 2
videos: []
sensor: noisy
domain_randomization: true
camera_size: 112
