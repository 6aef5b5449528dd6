# The paper's YCB table, Complex Stack: two pairs On(A,B), On(C,D) over five YCB objects,
# the `complex_stack` variant of the task suite (Simple Stack with a goal template), on
# the sensor-only setting: `rgbd` perception (no simulator segmentation or poses) from
# the `noisy` depth/colour sensor under domain randomization. The paper's nine rows:
# nesy (ours), nesy-noinfo (no information gathering), oracle (perfect perception),
# symbolic-threshold (a traditional planner on thresholded perception), ltn, predinet,
# ns-vqa (each with its own sensor-only translator); NS-CL is not built (docs/baselines.md).
#   nesy-maniskill eval --protocol eval/ycb_complex.yaml
name: ycb_complex
description: >
  Complex Stack: goal On(A,B), On(C,D) over exactly five YCB objects, Panda and UR5,
  the NeSy policy family, the POMDP baselines and the neural-symbolic baselines, on
  sensor-only perception (rgbd, noisy sensor, domain randomization), 50 paired seeds.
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
  - {name: ltn, config: policies/ltn.yaml}
  - {name: predinet, config: policies/predinet.yaml}
  - {name: ns-vqa, config: policies/ns-vqa.yaml}
translator: rgbd
sensor: noisy
domain_randomization: true
object_set: ycb
trials: 50
seed_base: 2000
max_actions: 20
workers: 2
