# Settings of the `nesy` policy (nesy_maniskill.policies.nesy.NesyConfig).
# The variants nesy-noinfo / nesy-paper / symbolic-threshold / oracle start from the same settings.
# tau_plan, belief_memory and max_retries were tuned on seeds 5000-5049 only
# (eval/tuning_nesy.yaml, docs/results/tuning_nesy: rgbd on the noisy sensor at 112 px,
# Simple and Clear+Stack, Panda, 100 episodes per setting, code since policies never act on
# unlocated objects): the highest pooled success, 63 %, was belief memory at tau 0.73 with
# six information actions at most (memory-less at the paper's 0.73: 60 %; memory at tau
# 0.55/0.65/0.73/0.8/0.9 with three: 56/60/57/59/58 %; with one: 58 %). No paired difference
# from the paper loop is significant (McNemar p >= 0.51): the rule was "highest pooled
# success wins, the shipped setting on a tie", stated before the runs. The paper's
# memory-less loop is `nesy-paper`.
tau_plan: 0.73         # atoms with p > tau are certain-true, p < 1 - tau certain-false
belief_memory: 0.5     # > 0 carries the belief across decisions (0: plan on each perception alone)
info_gathering: true   # look_closer / push_obstacle on critical uncertain atoms
max_retries: 6         # information actions in a row before committing (R)
monitor: true          # check each action's expected effects after re-perceiving
flip_checks: 8         # uncertain On atoms tested for "would flipping it change the plan"
look_cost: 1.0
push_cost: 2.0
occluded_below: 0.5    # an object less visible than this may be uncovered by a push
planner_expansions: 200000  # A* nodes per planning call; no clock, so a seed is one episode however loaded
tau_stop: 0.9          # a stop needs every goal atom at p >= tau_stop, else the policy looks first
                       # (nesy-noinfo, symbolic-threshold: cannot look, stop as before and record
                       # the goal's probabilities); a prior, to be tuned on seeds 5000-5049 in the
                       # final tuning issue
search_actions: 6      # information actions one search for a lost object may take before
                       # "search exhausted" (looks at what could hide it, pushes where a look cannot see)
# Not set here (NesyConfig's default applies):
# effect_confidence: 0.9 # with belief_memory: p given to a succeeded action's expected effects
