# Tuning POMCP on the tuning seeds 5000-5049 only (never an evaluation seed), at the
# perception level eval/realistic.yaml runs (rgbd, noisy sensor with domain
# randomization, 112 px cameras), on Simple Stack (each POMCP episode costs ~1 s per
# decision, so one task): the UCB exploration constant and the model's On miss rate
# (0.4 in every entry but the last, shipped when this ran, as rgbd at 112 px misses 39 %
# of On atoms and reports 5 % false ones, docs/results/perception_sensors/noisy_112.json;
# tried: 0.01, measured on the privileged geometric translator; 0.01 is shipped since
# eval/tuning_despot.yaml, whose model is shared).
# The winner goes into policies/pomcp.yaml; the entries name 0.4 so that a rerun repeats them.
#   nesy-maniskill eval --protocol eval/tuning_pomcp.yaml --workers 2 --out runs/tuning_pomcp
name: tuning_pomcp
description: >
  POMCP exploration constant (25/50/100) and On confusion (rgbd@112's measured
  miss rate 0.4, or the privileged translator's 0.01) on tuning seeds 5000-5049; Simple Stack,
  Panda, rgbd on the noisy sensor at 112 px with domain randomization.
tasks: [simple_stack]
robots: [panda]
policies:
  - {name: pomcp, label: c50-d30, config: policies/pomcp.yaml, settings: {model: {on_false_negative: 0.4}}}
  - {name: pomcp, label: c25-d30, config: policies/pomcp.yaml, settings: {exploration_const: 25.0, model: {on_false_negative: 0.4}}}
  - {name: pomcp, label: c100-d30, config: policies/pomcp.yaml, settings: {exploration_const: 100.0, model: {on_false_negative: 0.4}}}
  - {name: pomcp, label: c50-d30-fn0.01, config: policies/pomcp.yaml, settings: {model: {on_false_negative: 0.01}}}
translator: rgbd
sensor: noisy
domain_randomization: true
camera_size: 112
object_set: ycb
trials: 50
seed_base: 5000
max_actions: 20
workers: 2
