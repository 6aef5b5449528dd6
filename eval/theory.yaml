# The theory experiments (nesy-maniskill theory): nesy at five tau_plan values on Simple
# Stack with the noisy translator, whose flips and occlusion losses give the policy
# uncertain atoms to gather information on (the geometric translator is nearly certain).
#   nesy-maniskill eval --protocol eval/theory.yaml --workers 2 --out runs/theory
#   nesy-maniskill theory runs/theory
name: theory
description: >
  nesy with tau_plan 0.5, 0.6, 0.7, 0.8, 0.9 on simple_stack with the panda, the noisy
  translator and 12 paired seeds: uncertainty reduction per information action, the
  convergence bound, the tau sweep and the MRF energies.
tasks: [simple_stack]
robots: [panda]
policies:
  - {name: nesy, label: nesy-tau50, config: policies/nesy.yaml, settings: {tau_plan: 0.5}}
  - {name: nesy, label: nesy-tau60, config: policies/nesy.yaml, settings: {tau_plan: 0.6}}
  - {name: nesy, label: nesy-tau70, config: policies/nesy.yaml, settings: {tau_plan: 0.7}}
  - {name: nesy, label: nesy-tau80, config: policies/nesy.yaml, settings: {tau_plan: 0.8}}
  - {name: nesy, label: nesy-tau90, config: policies/nesy.yaml, settings: {tau_plan: 0.9}}
translator: noisy
object_set: auto
trials: 12
seed_base: 2000
max_actions: 20
workers: 2
