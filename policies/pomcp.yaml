# Settings of the `pomcp` policy (nesy_maniskill.policies.pomdp.POMCPConfig).
# POMCP: Silver & Veness, "Monte-Carlo Planning in Large POMDPs", NeurIPS 2010.
sims: 20000              # simulations per decision: a count, so a seed is one episode however
                         # loaded the machine; about what the former 1 s budget gave on this
                         # machine on the benchmark's beliefs: median 18,730 (quartiles 16,840 and
                         # 48,530) over the 5,282 decisions of docs/results/realistic (2 workers),
                         # 32,000-51,000 per s on `bench pomdp --time-budget 1` (4-8 objects, loaded)
time_budget_s: null      # seconds per decision (alone, or with sims: the first to run out) remain
                         # an option for timing studies, never a protocol's setting
exploration_const: 50.0  # UCB1 c; S&V: R_hi - R_lo of rollout returns (60-100 here), halved;
                         # tuning seeds (eval/tuning_pomcp.yaml, policies that never act on
                         # unlocated objects nor retry refused ones): 50: 30 %, 25 and 100: 26 %
discount: 0.95
max_depth: 30            # simulated steps per simulation, tree and rollout together
particles: 1000          # configurations sampled from each new perception
stop_at: 0.9             # stop when the particles put this much mass on the goal holding
seed: 0
model:                   # the stacking POMDP (StackingModelConfig)
  pick_fail: 0.006       # skills bench, 100 seeds x 3 tasks x 2 robots: 6 of 1066 picks failed
  place_fail: 0.004      # ... and 4 of 1060 places
  push_fail: 0.05        # too few pushes measured (1) to estimate; a prior
  on_false_positive: 0.01  # geometric translator, 1000 scenes per band: On FP 0.0001; floored at 0.01
  on_false_negative: 0.01  # shared with despot.yaml so the two compare searches, not models;
                           # tuning seeds 5000-5049: POMCP 30 % with 0.01 and with rgbd@112's
                           # measured 0.4 (eval/tuning_pomcp.yaml), DESPOT 44 % against 42 %
                           # (eval/tuning_despot.yaml): 0.01; no difference significant
  closer_factor: 0.3     # a closer look's confusion relative to the plain view
  occluded_below: 0.5    # a closer look cannot see objects less visible than this
  goal_reward: 100.0
  step_cost: 1.0
  failure_penalty: 10.0  # failed pick / place, unsafe push
