# The POMDP-baselines issue's measurement: pomcp and despot beside nesy with the geometric
# translator on every task and robot, 20 paired seeds each (YCB objects when installed).
#   nesy-maniskill eval --protocol eval/pomdp_check.yaml --workers 2 --out runs/pomdp_check
name: pomdp_check
description: >
  nesy, pomcp and despot on simple_stack, deep_stack and clear_stack with panda and ur5,
  20 paired seeds, the geometric translator, the tasks' default object counts and the
  POMDP solvers' default budgets (1 s per decision).
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda, ur5]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: pomcp, config: policies/pomcp.yaml}
  - {name: despot, config: policies/despot.yaml}
translator: geometric
object_set: auto
trials: 20
seed_base: 500
max_actions: 20
workers: 2
