name: tuning_pomcp
description: 'POMCP exploration constant (25/50/100) and On confusion (shipped: rgbd@112''s
  measured miss rate 0.4, or the privileged translator''s 0.01) on tuning seeds 5000-5049;
  Simple Stack, Panda, rgbd on the noisy sensor at 112 px with domain randomization.

  '
tasks:
- simple_stack
robots:
- panda
policies:
- name: pomcp
  label: c50-d30
  settings:
    discount: 0.95
    exploration_const: 50.0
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
    seed: 0
    sims: null
    stop_at: 0.9
    time_budget_s: 1.0
- name: pomcp
  label: c25-d30
  settings:
    discount: 0.95
    exploration_const: 25.0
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
    seed: 0
    sims: null
    stop_at: 0.9
    time_budget_s: 1.0
- name: pomcp
  label: c100-d30
  settings:
    discount: 0.95
    exploration_const: 100.0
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
    seed: 0
    sims: null
    stop_at: 0.9
    time_budget_s: 1.0
- name: pomcp
  label: c50-d30-fn0.01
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
