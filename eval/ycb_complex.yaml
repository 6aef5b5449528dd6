# The paper's YCB table, Complex Stack: two pairs On(A,B), On(C,D) over five YCB objects,
# the `complex_stack` variant of the task suite (Simple Stack with a goal template).
#   nesy-maniskill eval --protocol eval/ycb_complex.yaml
name: ycb_complex
description: >
  Complex Stack: goal On(A,B), On(C,D) over exactly five YCB objects, Panda and UR5,
  the NeSy policy family and the POMDP baselines, 50 paired seeds.
suite: tasks/stacking.yaml
tasks: [complex_stack]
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
seed_base: 2000
max_actions: 20
workers: 2
