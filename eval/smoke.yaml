# Smoke protocol: every part of the evaluator on a few short episodes (seconds on 2 CPU cores).
#   nesy-maniskill eval --protocol eval/smoke.yaml
name: smoke
description: >
  One task, one robot, the four registered NeSy-family policies, two paired seeds,
  three objects (YCB when installed, else their primitive stand-ins) and a short action
  budget, perceived from the noisy sensor by the sensor-only rgbd translator.
tasks: [simple_stack]
robots: [panda]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: nesy-noinfo, config: policies/nesy.yaml}
  - {name: symbolic-threshold, config: policies/nesy.yaml}
  - {name: oracle, config: policies/nesy.yaml}
# Perception from the sensors alone, as a real robot has it: rgbd picks its identity
# model by the looks the catalogue says (YCB or stand-ins); oracle reads the true state.
translator: rgbd
sensor: noisy
object_set: auto
num_objects: 3
trials: 2
seed_base: 0
max_actions: 12
# In this process: for 8 short episodes the start-up of worker processes (ManiSkill, torch
# and an env each) costs more than they save; measured on 2 cores, 14 s here against 30 s
# with 2 workers. Larger protocols keep 2 (or --workers N).
workers: 0
