# Settings of the `despot` policy (nesy_maniskill.policies.pomdp.DESPOTConfig).
# AR-DESPOT: Ye, Somani, Hsu & Lee, "DESPOT: Online POMDP Planning with
# Regularization", JAIR 58, 2017; K and xi are the paper's defaults, the trial count stands
# for its 1 s budget.
sims: 1000               # trials per decision (fewer where the gap closes first): a count, so a
                         # seed is one episode however loaded the machine; about what the former
                         # 1 s budget gave on this machine where it bound (4,006 of 5,266 decisions of
                         # docs/results/realistic, 2 workers): median 1,166 (quartiles 443 and 3,345);
                         # 1,150-2,390 per s on `bench pomdp --time-budget 1` (4-8 objects, loaded)
time_budget_s: null      # seconds per decision (alone, or with sims: the first to run out) remain
                         # an option for timing studies, never a protocol's setting
scenarios: 500           # K sampled scenarios
xi: 0.95                 # target gap: stop descending where the gap is below xi * root gap
pruning_constant: 0.01   # lambda, the regularisation per policy node (0 = plain DESPOT)
discount: 0.95
max_depth: 30            # search horizon (steps)
particles: 1000          # configurations sampled from each new perception; K drawn from them
stop_at: 0.9             # stop when the particles put this much mass on the goal holding
seed: 0
model:                   # the stacking POMDP (StackingModelConfig), as in pomcp.yaml
  pick_fail: 0.006       # skills bench, 100 seeds x 3 tasks x 2 robots: 6 of 1066 picks failed
  place_fail: 0.004      # ... and 4 of 1060 places
  push_fail: 0.05        # too few pushes measured (1) to estimate; a prior
  on_false_positive: 0.01  # geometric translator, 1000 scenes per band: On FP 0.0001; floored at 0.01
  on_false_negative: 0.01  # the POMDP's, shared with pomcp.yaml; tuned (eval/tuning_despot.yaml,
                           # seeds 5000-5049): 44 % against 42 % for rgbd@112's measured miss
                           # rate 0.4 (POMCP tied at 30 % on both); no difference significant
  closer_factor: 0.3
  occluded_below: 0.5
  goal_reward: 100.0
  step_cost: 1.0
  failure_penalty: 10.0
