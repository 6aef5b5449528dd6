# Tuning DESPOT on the tuning seeds 5000-5049 only (never an evaluation seed), at the
# perception level eval/realistic.yaml runs (rgbd, noisy sensor with domain
# randomization, 112 px cameras), on Simple Stack (a DESPOT episode costs ~1 s per
# decision, so one task), after its search was batched over its K = 500 scenarios:
# the regularisation lambda (0.01 shipped, 0.1), the search depth (30 shipped, 15) and the
# model's On miss rate (rgbd@112's measured 0.4, shared with POMCP, or the old 0.01).
# The winner goes into policies/despot.yaml (0.01 won, and is shipped since; the other
# entries name 0.4, shipped when this ran, so that a rerun repeats them).
#   nesy-maniskill eval --protocol eval/tuning_despot.yaml --workers 2 --out runs/tuning_despot
name: tuning_despot
description: >
  DESPOT regularisation (0.01/0.1), depth (30/15) and On confusion (rgbd@112's measured
  miss rate 0.4, or 0.01) on tuning seeds 5000-5049; Simple Stack, Panda, rgbd on the
  noisy sensor at 112 px with domain randomization.
tasks: [simple_stack]
robots: [panda]
policies:
  - {name: despot, label: l0.01-d30, config: policies/despot.yaml, settings: {model: {on_false_negative: 0.4}}}
  - {name: despot, label: l0.1-d30, config: policies/despot.yaml, settings: {pruning_constant: 0.1, model: {on_false_negative: 0.4}}}
  - {name: despot, label: l0.01-d15, config: policies/despot.yaml, settings: {max_depth: 15, model: {on_false_negative: 0.4}}}
  - {name: despot, label: l0.01-d30-fn0.01, config: policies/despot.yaml, settings: {model: {on_false_negative: 0.01}}}
translator: rgbd
sensor: noisy
domain_randomization: true
camera_size: 112
object_set: ycb
trials: 50
seed_base: 5000
max_actions: 20
workers: 2
