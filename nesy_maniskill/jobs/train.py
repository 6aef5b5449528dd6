"""``nesy-maniskill train``: train the learned translator on a generated dataset.

Example (the ``cpu`` preset: about an hour on two cores for ~2,000 scenes)::

    nesy-maniskill train --data runs/data/cpu2k --out runs/ckpt/cpu2k.pt --config cpu --threads 1

``--model`` picks the trainer (:data:`TRAINERS`). ``--model end-to-end`` trains the
``end-to-end`` policy on ``generate-data --demos`` data
(:mod:`nesy_maniskill.policies.end_to_end.training`; ``--epochs``, ``--batch-size``
(episodes), ``--lr``, ``--max-train-scenes`` (episodes), ``--time-limit-min``, ``--seed``).
``--model ltn`` / ``--model predinet`` train the baselines instead
(:mod:`nesy_maniskill.perception.baselines.training`) on the same kind of data set, with
``--epochs``, ``--batch-size``, ``--lr``, ``--max-train-scenes``, ``--time-limit-min``,
``--seed``; the network options (``--config``, ``--image-size``, ``--device``,
``--no-posthoc``) are the learned translator's only::

    nesy-maniskill train --model ltn --data runs/data/noisy1200 --out runs/ckpt/ltn.pt --threads 1

``--model sac`` trains the ``sac`` policy with options of its own
(:mod:`nesy_maniskill.jobs.train_sac`). The learned translator's options and presets are
:mod:`nesy_maniskill.perception.learned.config`'s settings; every training loop imports
torch, so it is imported only once the options are checked.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from typing import Any

from nesy_maniskill.errors import UserError
from nesy_maniskill.perception.learned.config import PRESETS, TrainConfig, scaled_milestones

Trainer = Callable[[Sequence[str]], int]
"""A ``--model``'s trainer: the command's arguments in, the exit status out."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nesy-maniskill train",
        description="Train the learned translator (or, with --model, the ltn / predinet baseline) on a generated dataset.",
    )
    p.add_argument("--model", choices=list(TRAINERS), default=DEFAULT_MODEL,
                   help="what to train: the learned translator's network (default) or a baseline")
    p.add_argument("--data", required=True, help="dataset directory (from generate-data)")
    p.add_argument("--out", required=True, help="checkpoint file to write")
    p.add_argument("--config", choices=sorted(PRESETS),
                   help="preset: 'cpu' (about an hour on 2 cores, the default) or 'paper' (GPU)")
    p.add_argument("--epochs", type=int, help="override the preset's epochs (milestones scale)")
    p.add_argument("--image-size", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--max-train-scenes", type=int, help="use only the first N training scenes")
    p.add_argument("--time-limit-min", type=float, help="stop after the epoch that passes this")
    p.add_argument("--seed", type=int)
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--no-posthoc", action="store_true",
                   help="skip the threshold/calibration fit and the test scores")
    p.add_argument("--features-cache", metavar="NPZ",
                   help="baselines only: keep the rgbd detector's arrays of the data set here (shared by ltn and predinet runs)")
    p.add_argument("--permute-objects", action="store_true",
                   help="baselines only: shuffle each scene's object slots per batch (for predinet)")
    p.add_argument("--freeze-encoder", action="store_true",
                   help="end-to-end only: keep the whole ResNet-18 frozen (default: layer4 is fine-tuned)")
    p.add_argument("--no-progress", action="store_true")
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    if args.features_cache is not None or args.permute_objects or args.freeze_encoder:
        raise ValueError("--features-cache and --permute-objects apply to --model ltn|predinet only, "
                         "--freeze-encoder to --model end-to-end only")
    config = PRESETS[args.config or "cpu"]
    changes: dict[str, Any] = {}
    for name in ("image_size", "batch_size", "lr", "max_train_scenes", "time_limit_min", "seed"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.epochs is not None:
        changes["epochs"] = args.epochs
        changes["lr_milestones"] = scaled_milestones(args.epochs)
    return dataclasses.replace(config, **changes)


def baseline_config(args: argparse.Namespace):
    """The baseline training settings of ``--model ltn|predinet``."""
    from nesy_maniskill.perception.baselines.training import BaselineTrainConfig

    foreign = [f"--{name.replace('_', '-')}" for name in ("config", "image_size")
               if getattr(args, name) is not None]
    foreign += ["--no-posthoc"] if args.no_posthoc else []
    foreign += ["--device"] if args.device != "cpu" else []
    if foreign:
        raise ValueError(f"{foreign} apply to the learned translator only, not --model {args.model}")
    changes = {name: getattr(args, name) for name in
               ("epochs", "batch_size", "lr", "max_train_scenes", "time_limit_min", "seed")
               if getattr(args, name) is not None}
    return BaselineTrainConfig(model=args.model, permute_objects=args.permute_objects, **changes)


def train_baseline_translator(args: argparse.Namespace) -> int:
    """``--model ltn|predinet``: a neural-symbolic baseline's translator."""
    import torch

    from nesy_maniskill.perception.baselines.training import train_baseline

    config = baseline_config(args)
    if args.threads:
        torch.set_num_threads(args.threads)
    meta = train_baseline(config, args.data, args.out, progress=not args.no_progress,
                          features_cache=args.features_cache)
    print(f"{args.out}: {args.model}, best epoch {meta['best_epoch']} of {meta['epochs_run']} "
          f"({meta['stopped']}), {meta['features_seconds']:.0f} s detector features, "
          f"{meta['train_seconds']:.0f} s training")
    if "test" in meta:
        test = meta["test"]
        print(f"  test macro F1 {test['macro_f1_all']:.3f} (all atoms), {test['macro_f1_seen']:.3f} (seen objects)")
        for rel, s in test["relations"].items():
            a = s["all"]
            print(f"  test {rel:9s} P {a['precision']:.3f} R {a['recall']:.3f} F1 {a['f1']:.3f}")
    return 0


def train_translator(args: argparse.Namespace) -> int:
    """``--model relation-net`` (the default): the learned translator."""
    config = config_from_args(args)
    import torch  # (here, not at the top: --help and bad options answer without it)

    from nesy_maniskill.perception.learned.training import train

    if args.threads:
        torch.set_num_threads(args.threads)
    result = train(config, args.data, args.out, args.device, not args.no_progress,
                   not args.no_posthoc)
    meta = result.metadata
    print(f"{args.out}: best epoch {meta['best_epoch']} of {meta['epochs_run']} "
          f"({meta['stopped']}), val macro F1 {meta['best_val_f1']:.3f}, "
          f"{meta['epoch_train_seconds_mean']:.0f} s/epoch")
    if "test" in meta:
        for rel, s in meta["test"]["relations"].items():
            print(f"  test {rel:9s} P {s['precision']:.3f} R {s['recall']:.3f} F1 {s['f1']:.3f} "
                  f"ECE {s['ece']:.3f} (raw {s['ece_raw']:.3f}) threshold {s['threshold']:.2f}")
    return 0


def train_end_to_end(args: argparse.Namespace) -> int:
    """``nesy-maniskill train --model end-to-end``: the shared options that apply here."""
    foreign = [f"--{n.replace('_', '-')}" for n in ("config", "image_size", "features_cache")
               if getattr(args, n) is not None]
    foreign += [flag for flag, on in (("--permute-objects", args.permute_objects),
                                      ("--no-posthoc", args.no_posthoc), ("--device", args.device != "cpu")) if on]
    if foreign:
        raise ValueError(f"{foreign} do not apply to --model end-to-end")
    names = {"epochs": "epochs", "batch_size": "batch_episodes", "lr": "lr", "seed": "seed",
             "time_limit_min": "time_limit_min", "max_train_scenes": "max_train_episodes"}
    import torch

    from nesy_maniskill.policies.end_to_end.training import E2ETrainConfig, train_e2e

    config = E2ETrainConfig(train_layer4=not args.freeze_encoder,
                            **{ours: getattr(args, theirs) for theirs, ours in names.items()
                               if getattr(args, theirs) is not None})
    if args.threads:
        torch.set_num_threads(args.threads)
    meta = train_e2e(config, args.data, args.out, progress=not args.no_progress)
    val = meta["val"]
    print(f"{args.out}: end-to-end, best epoch {meta['best_epoch']} of {meta['epochs_run']} ({meta['stopped']}), "
          f"{meta['train_episodes']} training episodes ({meta['train_decisions']} decisions), "
          f"{meta['train_seconds']:.0f} s; val accuracy kind {val['kind']:.3f} object {val['object']:.3f} "
          f"target {val['target']:.3f} decision {val['decision']:.3f}")
    return 0


def _with_shared_options(train: Callable[[argparse.Namespace], int]) -> Trainer:
    """A trainer of the options :func:`build_parser` declares; its ``ValueError`` (bad
    settings, a data set that is missing or incomplete) becomes one line."""
    def run(argv: Sequence[str]) -> int:
        args = build_parser().parse_args(argv)
        if args.threads < 0:
            raise UserError(f"train: --threads must be >= 0, got {args.threads}")
        try:
            return train(args)
        except ValueError as e:
            raise UserError(f"train: {e}") from None

    return run


def _train_sac(argv: Sequence[str]) -> int:
    from nesy_maniskill.jobs.train_sac import main as train_sac

    return train_sac(argv)


DEFAULT_MODEL = "relation-net"
TRAINERS: dict[str, Trainer] = {
    DEFAULT_MODEL: _with_shared_options(train_translator),
    "ltn": _with_shared_options(train_baseline_translator),
    "predinet": _with_shared_options(train_baseline_translator),
    "end-to-end": _with_shared_options(train_end_to_end),
    "sac": _train_sac,  # a policy trained without a data set, on options of its own
}
"""``--model`` -> its trainer: the learned translator's network (``relation-net``), a
baseline translator's (``ltn``, ``predinet``), or a learning policy's (``end-to-end``:
the policy network of :mod:`nesy_maniskill.policies.end_to_end`, on ``generate-data
--demos`` data; ``sac``: :mod:`nesy_maniskill.jobs.train_sac`)."""


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    model = argparse.ArgumentParser(add_help=False)
    model.add_argument("--model", default=DEFAULT_MODEL)
    chosen = model.parse_known_args(argv)[0].model
    # an unknown name goes to the shared parser, whose usage names the valid choices
    return TRAINERS.get(chosen, TRAINERS[DEFAULT_MODEL])(argv)


if __name__ == "__main__":
    raise SystemExit(main())
