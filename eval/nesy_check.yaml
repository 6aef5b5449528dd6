# The planner-and-policy issue's measurement: `nesy` with the geometric translator on every
# task and robot, 20 seeds each (YCB objects when installed).
#   nesy-maniskill eval --protocol eval/nesy_check.yaml --workers 2 --out runs/nesy_check
name: nesy_check
description: >
  nesy on simple_stack, deep_stack and clear_stack with panda and ur5, 20 paired seeds,
  the geometric translator and the tasks' default object counts.
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda, ur5]
policies:
  - {name: nesy, config: policies/nesy.yaml}
translator: geometric
object_set: auto
trials: 20
seed_base: 500
max_actions: 24
workers: 2
