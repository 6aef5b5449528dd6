# Settings of the `predinet` baseline policy (nesy_maniskill.policies.baselines): symbolic-threshold
# (tau_plan 0.5, no information actions, no monitoring: fixed by the class) on the `predinet`
# translator's thresholded state, without the MRF. Only the planner's budget is left to set.
planner_expansions: 200000  # A* nodes per planning call (a count, no clock: a seed is one episode)
