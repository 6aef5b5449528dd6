# Crowded tables: the suite's 8-10-object variants of Simple and Deep Stack, where objects
# hide each other most, to see whether information gathering pays off there.
#   nesy-maniskill eval --protocol eval/crowded.yaml --workers 2 --out runs/crowded
name: crowded
description: >
  simple_stack_crowded and deep_stack_crowded (8-10 YCB objects) on the Panda, the four
  NeSy-family policies (oracle perception as the upper bound), 20 paired seeds.
suite: tasks/stacking.yaml
tasks: [simple_stack_crowded, deep_stack_crowded]
robots: [panda]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: nesy-noinfo, config: policies/nesy.yaml}
  - {name: symbolic-threshold, config: policies/nesy.yaml}
  - {name: oracle, config: policies/nesy.yaml}
translator: geometric
object_set: ycb
trials: 20
seed_base: 3000
max_actions: 20
workers: 2
