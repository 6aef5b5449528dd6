# Settings of the `end-to-end` policy (nesy_maniskill.policies.end_to_end): the paper's neural
# end-to-end baseline (ResNet-18 + LSTM imitation of the scripted oracle), acting from the scene
# camera's sensor frames; its skills' object positions come from the sensor-only `rgbd`
# translator (fixed by the class), no MRF, no planner. Train with
# `nesy-maniskill train --model end-to-end --data DEMOS --out FILE` (see docs/learning_baselines.md).
checkpoint: null  # null: the shipped nesy_maniskill/assets/checkpoints/end_to_end.pt
