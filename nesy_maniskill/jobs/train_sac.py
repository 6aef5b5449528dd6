"""``nesy-maniskill train --model sac``: train SAC on the model environment, write the
checkpoint, the curve's JSON and its plot.

Example (the shipped checkpoint; under ``nice`` on a shared CPU)::

    nice -n 15 nesy-maniskill train --model sac --out nesy_maniskill/assets/checkpoints/sac.pt \\
        --minutes 40 --threads 1 --curve-dir docs/results/sac

No ``--data``: SAC makes its own experience from the stacking POMDP's generative model.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from nesy_maniskill.errors import UserError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="nesy-maniskill train --model sac",
                                description="Train the discrete SAC policy on the stacking POMDP's model.")
    p.add_argument("--model", choices=("sac",), default="sac")
    p.add_argument("--out", required=True, help="checkpoint file to write")
    p.add_argument("--minutes", type=float, help="wall-clock budget (default: the config's 40)")
    p.add_argument("--steps", type=int, help="model-step budget (default: the config's 5,000,000)")
    p.add_argument("--envs", type=int, help="parallel model episodes")
    p.add_argument("--seed", type=int)
    p.add_argument("--eval-episodes", type=int, help="greedy model episodes per family at the end (default 500)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--curve-dir", help="write curve.json and curve.png here")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import dataclasses

    import torch

    from nesy_maniskill.policies.sac.training import SACConfig, save_checkpoint, train

    changes = {k: v for k, v in (("time_limit_min", args.minutes), ("total_steps", args.steps),
                                 ("envs", args.envs), ("seed", args.seed),
                                 ("eval_episodes", args.eval_episodes)) if v is not None}
    try:
        config = dataclasses.replace(SACConfig(), **changes)
    except ValueError as e:
        raise UserError(f"train --model sac: {e}") from None
    if args.threads < 1:
        raise UserError(f"train --model sac: --threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    learner, meta = train(config, progress=not args.no_progress)
    save_checkpoint(args.out, learner, meta)
    if args.curve_dir:
        from nesy_maniskill.policies.sac.plot import plot_curve

        out = Path(args.curve_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "curve.json").write_text(json.dumps(
            {k: meta[k] for k in ("steps", "seconds", "stopped", "updates", "eval", "curve")}, indent=1))
        plot_curve(meta, out / "curve.png")
    print(f"{args.out}: {meta['steps']:,} model steps in {meta['seconds'] / 60:.1f} min ({meta['stopped']})")
    for fam, e in meta["eval"].items():
        print(f"  greedy {fam:14s} model success {e['success']:.3f}  return {e['return']:7.2f}")
    return 0
