# Belief memory under uncertain perception: nesy and its no-information ablation with the
# belief carried across decisions (belief_memory 0.5, untuned), against plain nesy and the
# thresholded baseline, on the same tasks, seeds and noisy translator as eval/noisy.yaml.
#   nesy-maniskill eval --protocol eval/noisy_memory.yaml --workers 2 --out runs/noisy_memory
name: noisy_memory
description: >
  Simple Stack and Clear+Stack on the Panda with the noisy translator; nesy with and without
  belief memory, nesy-noinfo with it, symbolic-threshold; 20 paired seeds (those of noisy.yaml).
tasks: [simple_stack, clear_stack]
robots: [panda]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: nesy, label: nesy-memory, config: policies/nesy.yaml, settings: {belief_memory: 0.5}}
  - {name: nesy-noinfo, label: nesy-noinfo-memory, config: policies/nesy.yaml, settings: {belief_memory: 0.5}}
  - {name: symbolic-threshold, config: policies/nesy.yaml}
translator: noisy
object_set: ycb
trials: 20
seed_base: 4000
max_actions: 20
workers: 2
