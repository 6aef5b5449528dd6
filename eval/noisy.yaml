# The paper's comparison where perception really is uncertain: the noisy translator (the
# true state through a stated noise model, see nesy_maniskill/perception/noise.py) in place
# of the geometric one, whose beliefs are near-certain on these scenes.
#   nesy-maniskill eval --protocol eval/noisy.yaml --workers 2 --out runs/noisy
name: noisy
description: >
  Simple Stack and Clear+Stack on the Panda with the noisy translator's default noise, all
  six policies (oracle: true state), 20 paired seeds.
tasks: [simple_stack, clear_stack]
robots: [panda]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: nesy-noinfo, config: policies/nesy.yaml}
  - {name: symbolic-threshold, config: policies/nesy.yaml}
  - {name: oracle, config: policies/nesy.yaml}
  - {name: pomcp, config: policies/pomcp.yaml}
  - {name: despot, config: policies/despot.yaml}
translator: noisy
object_set: ycb
trials: 20
seed_base: 4000
max_actions: 20
workers: 2
