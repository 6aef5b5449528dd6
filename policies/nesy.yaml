# Settings of the `nesy` policy (nesy_maniskill.policies.nesy.NesyConfig).
# The variants nesy-noinfo / symbolic-threshold / oracle start from the same settings.
tau_plan: 0.7          # atoms with p > tau are certain-true, p < 1 - tau certain-false
info_gathering: true   # look_closer / push_obstacle on critical uncertain atoms
max_retries: 3         # information actions in a row before committing (R)
monitor: true          # check each action's expected effects after re-perceiving
flip_checks: 8         # uncertain On atoms tested for "would flipping it change the plan"
look_cost: 1.0
push_cost: 2.0
occluded_below: 0.5    # an object less visible than this may be uncovered by a push
planner_timeout_s: 1.0
# Not set here (NesyConfig's defaults apply, so protocols reading this file keep their hash):
# belief_memory: 0.0     # > 0 carries the belief across decisions (see eval/noisy_memory.yaml)
# effect_confidence: 0.9 # with belief_memory: p given to a succeeded action's expected effects
