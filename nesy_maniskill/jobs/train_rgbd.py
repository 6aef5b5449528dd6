"""``nesy-maniskill train-rgbd``: fine-tune the sensor-only ``learned-rgbd`` translator.

Example (what made the shipped checkpoint; data rendered through the noisy sensor)::

    nesy-maniskill generate-data --scenes 1200 --out runs/data/noisy --sensor noisy --domain-randomization
    nesy-maniskill train-rgbd --data runs/data/noisy --out runs/ckpt/learned_rgbd.pt --threads 1

Training (:mod:`nesy_maniskill.perception.learned.sensor_training`) imports torch, so it is imported once the options are checked.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from nesy_maniskill.errors import UserError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="nesy-maniskill train-rgbd",
                                description="Fine-tune the sensor-only learned-rgbd translator.")
    p.add_argument("--data", required=True, help="dataset directory (from generate-data)")
    p.add_argument("--out", required=True, help="checkpoint file to write")
    p.add_argument("--init", default="", help="learned checkpoint to start from (default: the shipped one)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--lr", type=float, default=5e-5, help="learning rate of the pretrained parts")
    p.add_argument("--head-lr", type=float, default=2e-3, help="learning rate of the new identity head")
    p.add_argument("--time-limit-min", type=float, default=30.0, help="stop training after this (0: none)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.threads < 0:
            raise ValueError(f"--threads must be >= 0, got {args.threads}")
        import torch

        from nesy_maniskill.perception.learned.sensor_training import SensorTrainConfig, train_rgbd

        config = SensorTrainConfig(epochs=args.epochs, lr=args.lr, head_lr=args.head_lr,
                                   time_limit_min=args.time_limit_min,
                                   seed=args.seed, init=args.init)
        if args.threads:
            torch.set_num_threads(args.threads)
        checkpoint = train_rgbd(config, args.data, args.out, progress=not args.no_progress)
    except ValueError as e:
        raise UserError(f"train-rgbd: {e}") from None
    meta = checkpoint.metadata
    test = meta["test"]
    print(f"{args.out}: best epoch {meta['best_epoch']} of {meta['epochs_run']}; test macro F1 "
          f"{test['macro_f1']:.3f}, identity accuracy {test['identity_accuracy']:.3f} (coverage "
          f"{test['coverage']:.3f}), {meta['test_ms_per_frame']:.0f} ms/frame")
    for rel, s in test["relations"].items():
        print(f"  test {rel:9s} F1 {s['f1']:.3f} ECE {s['ece']:.3f} (raw {s['ece_raw']:.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
