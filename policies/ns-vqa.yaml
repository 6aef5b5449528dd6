# Settings of the `ns-vqa` baseline policy (nesy_maniskill.policies.baselines): symbolic-threshold
# (tau_plan 0.5, no information actions, no monitoring: fixed by the class) on the `ns-vqa`
# translator's thresholded state, without the MRF. Only the planner's budget is left to set.
planner_expansions: 200000  # A* nodes per planning call (a count, no clock: a seed is one episode)
