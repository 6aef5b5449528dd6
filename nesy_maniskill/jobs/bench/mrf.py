"""Benchmark: MRF construction, loopy BP and conditional entropies vs. number of objects.

Beliefs come from random block towers labelled by the ground-truth predicates and
blurred like a translator would: each atom's logit is ``+-confidence`` plus Gaussian
noise, so some atoms are wrong and the constraints have work to do. Timings are the
median over ``--repeats`` runs, in milliseconds, on whatever CPU runs it.

    nesy-maniskill bench mrf --objects 4 6 8 10 --repeats 20 --json mrf.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np

from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.symbolic.atoms import RELATIONS, ProbabilisticSymbolicState
from nesy_maniskill.symbolic.mrf import BPConfig, build_mrf, loopy_bp
from nesy_maniskill.symbolic.mrf_measures import conditional_entropies
from nesy_maniskill.symbolic.predicates import relation_matrices

BLOCK = 0.04


def tower_scene(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """AABB corners (lo, hi), each (n, 3), of n 4 cm cubes in 1-3 random towers."""
    n_towers = int(rng.integers(1, min(3, n) + 1))
    tower = rng.integers(0, n_towers, size=n)
    bases = rng.uniform(-0.25, 0.25, size=(n_towers, 2))
    height = np.zeros(n_towers)
    lo = np.zeros((n, 3))
    for i, t in enumerate(tower):
        lo[i, :2] = bases[t] - BLOCK / 2 + rng.normal(0, 0.003, 2)
        lo[i, 2] = height[t]
        height[t] += BLOCK
    return lo, lo + BLOCK


def noisy_belief(
    n: int, rng: np.random.Generator, confidence: float = 2.5, noise: float = 1.5
) -> ProbabilisticSymbolicState:
    """A translator-like belief over a random tower scene (see the module docstring)."""
    lo, hi = tower_scene(n, rng)
    truth = relation_matrices(lo, hi)
    probs = {}
    for rel in RELATIONS:
        z = np.where(truth[rel], confidence, -confidence) + rng.normal(0, noise, truth[rel].shape)
        p = 1.0 / (1.0 + np.exp(-z))
        if rel.arity == 2:
            if rel.symmetric:
                p = np.triu(p, 1) + np.triu(p, 1).T
            np.fill_diagonal(p, 0.0)
        probs[rel] = p
    return ProbabilisticSymbolicState(tuple(f"o{i}" for i in range(n)), probs)


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def run(sizes: list[int], repeats: int, seed: int, config: BPConfig) -> list[dict]:
    rows = []
    for n in sizes:
        belief = noisy_belief(n, np.random.default_rng([seed, n]))
        mrf = build_mrf(belief, eps=config.eps)
        result = loopy_bp(mrf, config)
        rows.append(
            {
                "objects": n,
                "atoms": sum(
                    int(np.size(p)) - (n if p.ndim == 2 else 0) for p in belief.probs.values()
                ),
                "variables": mrf.n_vars,
                "factors": mrf.n_edges,
                "iterations": result.report.iterations,
                "converged": result.report.converged,
                "violations_before": result.report.violations_before,
                "violations_after": result.report.violations_after,
                "energy_decrease": round(result.report.energy_decrease, 3),
                "build_ms": _median_ms(lambda b=belief: build_mrf(b, eps=config.eps), repeats),
                "bp_ms": _median_ms(lambda m=mrf: loopy_bp(m, config), repeats),
                "entropy_ms": _median_ms(
                    lambda m=mrf, r=result: conditional_entropies(m, r), repeats
                ),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="nesy-maniskill bench mrf", description=plain(__doc__.split("\n")[0])
    )
    parser.add_argument("--objects", type=int, nargs="+", default=[4, 6, 8, 10])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--damping", type=float, default=BPConfig.damping)
    parser.add_argument("--tol", type=float, default=BPConfig.tol)
    parser.add_argument("--json", metavar="PATH", help="also write the rows as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1 or any(n < 1 for n in args.objects):
        parser.error("--repeats and --objects must be >= 1")
    rows = run(args.objects, args.repeats, args.seed, BPConfig(damping=args.damping, tol=args.tol))
    widths = {c: max(len(c), 9) for c in rows[0]}
    print("  ".join(f"{c:>{w}}" for c, w in widths.items()))
    for row in rows:
        cells = (
            f"{v:>{widths[c]}.3f}" if isinstance(v, float) else f"{v!s:>{widths[c]}}"
            for c, v in row.items()
        )
        print("  ".join(cells))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"benchmark": "mrf", "repeats": args.repeats, "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
