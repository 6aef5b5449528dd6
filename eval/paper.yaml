# The paper's main comparison: three tasks x two robots x six policies x 50 paired seeds.
#   nesy-maniskill eval --protocol eval/paper.yaml --workers 2 --out runs/paper
# About 1,800 episodes: hours on 2 CPU cores; a killed run resumes where it stopped.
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
  - {name: pomcp, config: policies/pomcp.yaml}
  - {name: despot, config: policies/despot.yaml}
translator: geometric
object_set: ycb
trials: 50
seed_base: 1000
max_actions: 20
workers: 2
videos:
  - {task: simple_stack, robot: panda, policy: nesy, trial: 0}
  - {task: clear_stack, robot: ur5, policy: nesy, trial: 0}
