# The comparison on honestly uncertain perception: every registered policy on the three
# tasks and both robots, 50 paired seeds, on the sensor-only `rgbd` translator at the
# sensor level whose F1 is closest to the paper's 0.68: the noisy sensor with domain
# randomization at 112 px (rgbd F1 0.856; at 224 px it is 0.983, with stereo 0.936, ideal
# 0.990: docs/sensor_perception.md). Baselines bring their own translators (ltn,
# predinet, ns-vqa), end-to-end reads the sensor frames, oracle is the privileged upper
# bound. Settings are those tuned on seeds 5000-5049 (eval/tuning_*.yaml), never on these.
#   nesy-maniskill eval --protocol eval/realistic.yaml --workers 2 --out runs/realistic
name: realistic
description: >
  Simple, Deep and Clear+Stack, Panda and UR5, every policy (the NeSy family with the
  paper's memory-less loop, POMCP, DESPOT, LTN, PrediNet, NS-VQA-style, SAC, end-to-end,
  and the privileged oracle) on rgbd perception from the noisy sensor at 112 px with
  domain randomization; 50 paired seeds.
tasks: [simple_stack, deep_stack, clear_stack]
robots: [panda, ur5]
policies:
  - {name: nesy, config: policies/nesy.yaml}
  - {name: nesy-paper, config: policies/nesy.yaml, settings: {max_retries: 3}}  # the paper loop as tuned (paper-tau0.73)
  - {name: nesy-noinfo, config: policies/nesy.yaml}
  - {name: symbolic-threshold, config: policies/nesy.yaml}
  - {name: oracle, config: policies/nesy.yaml}
  - {name: pomcp, config: policies/pomcp.yaml}
  - {name: despot, config: policies/despot.yaml}
  - {name: ltn, config: policies/ltn.yaml}
  - {name: predinet, config: policies/predinet.yaml}
  - {name: ns-vqa, config: policies/ns-vqa.yaml}
  - {name: sac, config: policies/sac.yaml}
  - {name: end-to-end, config: policies/end-to-end.yaml}
translator: rgbd
sensor: noisy
domain_randomization: true
camera_size: 112
object_set: ycb
trials: 50
seed_base: 7000
max_actions: 20
workers: 2
