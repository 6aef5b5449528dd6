# Settings of the `sac` policy (nesy_maniskill.policies.sac.SACPolicyConfig).
# Discrete SAC: Christodoulou, "Soft Actor-Critic for Discrete Action Settings", arXiv:1910.07207, 2019;
# trained by `nesy-maniskill train --model sac` on the stacking POMDP's model (docs/baselines.md).
checkpoint: ""      # empty: the shipped nesy_maniskill/assets/checkpoints/sac.pt
stop_at: 0.9        # stop when every goal atom's probability reaches this, hand empty (as in training)
greedy: true        # the actor's most probable action (false: sample from it)
seed: 0             # for greedy: false
