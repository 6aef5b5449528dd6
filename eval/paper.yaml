# The paper's main comparison: three tasks x two robots x six policies x 50 paired seeds.
#   nesy-maniskill eval --protocol eval/paper.yaml --workers 8
# pomcp and despot must be registered in nesy_maniskill.policies before this runs
# (the run refuses to start otherwise and names the missing policies).
name: paper
description: >
  Simple, Deep and Clear+Stack on the Panda and the UR5; NeSy, its no-information
  ablation, the thresholded symbolic baseline, the oracle-perception upper bound and
  the POMCP / DESPOT baselines; 50 trials per cell on common seeds.
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda, ur5]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: nesy-noinfo, config: policies/nesy.yaml}
  - {name: symbolic-threshold, config: policies/nesy.yaml}
  - {name: oracle, config: policies/nesy.yaml}
  - pomcp
  - despot
translator: geometric
object_set: ycb
trials: 50
seed_base: 1000
max_actions: 20
workers: 2
videos:
  - {task: simple_stack, robot: panda, policy: nesy, trial: 0}
  - {task: clear_stack, robot: ur5, policy: nesy, trial: 0}
