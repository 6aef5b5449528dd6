"""Benchmark: POMCP and DESPOT decisions on stacking beliefs of 3-10 objects.

Beliefs are random stacking problems (:func:`~nesy_maniskill.planning.random_problems.
random_problem`) seen through a blurred perception (:func:`blurred_belief`): the true
On atoms get probabilities in ``[1 - blur, 1]`` and a few false ones in ``[0, blur]``,
so the particle belief really spreads over configurations. Each row reports the
solver's simulations (POMCP) or trials (DESPOT, K = ``--scenarios`` scenarios, 500 by
default as in Ye et al.) per second of search and the whole decision's milliseconds
(particle sampling included), averaged over the problems; the figures come from the
decisions' ``info`` (``sims``, ``search_ms``), as the runner stores them.
Run ``python -m nesy_maniskill.jobs.bench.pomdp --help`` (or ``nesy-maniskill bench
pomdp``) for the budgets.
"""

from __future__ import annotations

import argparse
import json
import random
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.planning.random_problems import random_problem
from nesy_maniskill.policies.pomdp.policy import DESPOTPolicy, POMCPPolicy
from nesy_maniskill.seeding import derive_seed
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, Relation, SymbolicState

SOLVERS = ("pomcp", "despot")


def blurred_belief(
    state: SymbolicState, rng: random.Random, blur: float = 0.3, spurious: int = 2
) -> ProbabilisticSymbolicState:
    """``state`` as an unsure perception would report it.

    True On atoms get ``p ~ U(1 - blur, 1)``, ``spurious`` random false On atoms
    ``p ~ U(0, blur)``, every other atom keeps its truth (0 or 1).
    """
    if not 0 <= blur < 0.5:
        raise ValueError(f"blur must lie in [0, 0.5), got {blur}")
    belief = ProbabilisticSymbolicState.from_state(state)
    on = np.array(belief.probs[Relation.ON], copy=True)
    n = len(state.objects)
    for i, j in zip(*np.nonzero(on > 0.5), strict=True):
        on[i, j] = rng.uniform(1 - blur, 1)
    false = [(i, j) for i in range(n) for j in range(n) if i != j and on[i, j] == 0]
    for i, j in rng.sample(false, min(spurious, len(false))):
        on[i, j] = rng.uniform(0, blur)
    return belief.with_probs({**belief.probs, Relation.ON: on})


def run(
    solvers: Sequence[str], sizes: Sequence[int], problems: int, sims: int | None,
    time_budget_s: float | None, scenarios: int, seed: int,
) -> list[dict]:
    rows = []
    for solver in solvers:
        for n in sizes:
            rng = random.Random(derive_seed(seed, "pomdp-bench", n))
            sims_per_s, ms = [], []
            for problem in range(problems):
                prob = random_problem(rng, n)
                belief = blurred_belief(prob.state, rng)
                settings = {"sims": sims, "time_budget_s": time_budget_s, "seed": seed}
                if solver == "pomcp":
                    policy: POMCPPolicy | DESPOTPolicy = POMCPPolicy(**settings)
                else:
                    policy = DESPOTPolicy(**settings, scenarios=scenarios)
                policy.reset(prob.state.objects, prob.goal, problem)
                d = policy.act(belief)
                if d.action is None:  # the blurred belief already believes the goal holds
                    continue
                sims_per_s.append(d.info["sims"] / (d.info["search_ms"] / 1e3))
                ms.append(d.plan_ms)
            if ms:
                rows.append({"solver": solver, "objects": n, "problems": len(ms),
                             "sims_per_s": float(np.mean(sims_per_s)),
                             "ms_per_decision": float(np.mean(ms))})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="nesy-maniskill bench pomdp", description=plain(__doc__.split("\n\n")[0]))
    ap.add_argument("--solvers", nargs="+", choices=SOLVERS, default=list(SOLVERS))
    ap.add_argument("--objects", nargs="+", type=int, default=[3, 5, 7, 10])
    ap.add_argument("--problems", type=int, default=3, help="random beliefs per size")
    ap.add_argument("--sims", type=int, default=200,
                    help="simulations (POMCP) / trials (DESPOT) per decision; 0 = no cap")
    ap.add_argument("--time-budget", type=float, default=0.0,
                    help="seconds per decision; 0 = no time limit (the default: count sims)")
    ap.add_argument("--scenarios", type=int, default=500, help="DESPOT's K")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    sims = args.sims or None
    budget = args.time_budget or None
    if sims is None and budget is None:
        ap.error("give --sims or --time-budget (or both)")
    if min(args.objects) < 2 or args.problems < 1:
        ap.error("need --objects >= 2 and --problems >= 1")
    rows = run(args.solvers, args.objects, args.problems, sims, budget, args.scenarios, args.seed)
    print(f"{'solver':<8}{'objects':>8}{'problems':>9}{'sims/s':>11}{'ms/decision':>13}")
    for r in rows:
        print(f"{r['solver']:<8}{r['objects']:>8}{r['problems']:>9}{r['sims_per_s']:>11.0f}"
              f"{r['ms_per_decision']:>13.1f}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
