"""Benchmark of :func:`~nesy_maniskill.planning.plan` on random stacking problems.

For 3, 5, 7 and 10 objects it plans ``--problems`` random problems (random stacks;
goals of 2-3 ``On`` atoms, sometimes plus a ``Clear``, as in the project's tasks) with
A* and the default heuristic, and reports the median and 95th-percentile wall time
per call and the mean plan length. Each size starts with one untimed warm-up call: it
parses the domain (once per process) and grounds the schemas (once per object list),
which is what a policy pays once per episode, not per decision. Every call afterwards
is timed in full: problem building, pruning, search.

Usage: ``nesy-maniskill bench planner [--problems N] [--seed S] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import random
import time
from pathlib import Path

import numpy as np

from nesy_maniskill.planning.planner import plan
from nesy_maniskill.planning.random_problems import random_problem
from nesy_maniskill.seeding import derive_seed

SIZES = (3, 5, 7, 10)


def run(problems: int, seed: int, sizes: tuple[int, ...] = SIZES) -> list[dict]:
    """One row per size: objects, problems, median_ms, p95_ms, mean_plan_length."""
    if problems < 1:
        raise ValueError(f"--problems must be at least 1, got {problems}")
    rows = []
    for n in sizes:
        rng = random.Random(derive_seed(seed, "planning-bench", n))
        warm = random_problem(rng, n)
        plan(warm.state, warm.goal, warm.holding)
        times, lengths = [], []
        for _ in range(problems):
            p = random_problem(rng, n, goal_size=(2, 3), clear_prob=0.3)
            t0 = time.perf_counter()
            result = plan(p.state, p.goal, p.holding)
            times.append((time.perf_counter() - t0) * 1000.0)
            if not result.solved:
                raise RuntimeError(f"planner returned {result.status} ({result.reason}) on a "
                                   f"solvable problem: {p}")
            lengths.append(len(result.plan))
        rows.append({
            "objects": n,
            "problems": problems,
            "median_ms": float(np.median(times)),
            "p95_ms": float(np.percentile(times, 95)),
            "mean_plan_length": float(np.mean(lengths)),
        })
    return rows


def format_table(rows: list[dict]) -> str:
    lines = [f"{'objects':>7} {'problems':>8} {'median ms':>10} {'p95 ms':>8} {'mean length':>11}"]
    for r in rows:
        lines.append(f"{r['objects']:>7} {r['problems']:>8} {r['median_ms']:>10.3f} "
                     f"{r['p95_ms']:>8.3f} {r['mean_plan_length']:>11.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="nesy-maniskill bench planner",
        description="Time A* planning on random stacking problems of 3, 5, 7 and 10 objects.",
    )
    parser.add_argument("--problems", type=int, default=200, help="problems per size (200)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument("--json", type=Path, default=None, metavar="PATH",
                        help="also write the rows as JSON to PATH")
    args = parser.parse_args(argv)
    if args.problems < 1:
        parser.error(f"--problems must be at least 1, got {args.problems}")
    rows = run(args.problems, args.seed)
    print(format_table(rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
