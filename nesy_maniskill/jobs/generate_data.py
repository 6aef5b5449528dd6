"""``nesy-maniskill generate-data``: render the learned translator's dataset.

Example (the paper's size; about 0.3 s a scene on one CPU core)::

    nesy-maniskill generate-data --scenes 10047 --out runs/data/paper --seed 0
    nesy-maniskill generate-data --scenes 1200 --out runs/data/noisy --sensor noisy --domain-randomization

Rerunning the same command resumes: finished shards are kept, the rest rendered.
``--demos`` renders the scripted oracle's demonstrations for the ``end-to-end`` policy
instead (:mod:`nesy_maniskill.jobs.demos`, its own options)::

    nesy-maniskill generate-data --demos --episodes 150 --out runs/data/demos
``--backend ray [--address auto|HOST:PORT] [--actors N]`` renders the shards on Ray
actors into the same folder (:mod:`nesy_maniskill.jobs.ray.data_ray`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from nesy_maniskill.errors import UserError
from nesy_maniskill.jobs.ray.cluster import add_arguments as add_backend_arguments
from nesy_maniskill.jobs.ray.cluster import import_ray, options_from_args
from nesy_maniskill.perception.learned.dataset import GenerationConfig, generate, render_here
from nesy_maniskill.tasks.sensors import available_sensors

_DEFAULTS = GenerationConfig()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nesy-maniskill generate-data",
        description="Render scenes of the stacking env with labels for the learned translator.",
    )
    p.add_argument("--out", required=True, help="dataset directory (created; resumed if it exists)")
    p.add_argument("--scenes", type=int, default=_DEFAULTS.scenes,
                   help=f"number of scenes (paper: {_DEFAULTS.scenes})")
    p.add_argument("--seed", type=int, default=_DEFAULTS.seed)
    p.add_argument("--shard-size", type=int, default=_DEFAULTS.shard_size,
                   help="scenes per HDF5 shard (the unit of resumption)")
    p.add_argument("--image-size", type=int, default=_DEFAULTS.image_size,
                   help="scene-camera resolution (square)")
    p.add_argument("--object-set", choices=("ycb", "primitive"), default=_DEFAULTS.object_set)
    p.add_argument("--sensor", choices=available_sensors(), default=_DEFAULTS.sensor,
                   help="the env's sensor model the scenes are rendered through (learned-rgbd: noisy)")
    p.add_argument("--domain-randomization", action="store_true",
                   help="per-episode lighting and camera-pose jitter (the env's option)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--demos", action="store_true",
                   help="the end-to-end policy's oracle demonstrations instead (see --demos --help)")
    add_backend_arguments(p, actors_default="one per CPU here; a cluster's CPUs")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--demos" in argv:
        from nesy_maniskill.jobs.demos import main as demos_main

        return demos_main([a for a in argv if a != "--demos"])
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    try:
        config = GenerationConfig(
            scenes=args.scenes, seed=args.seed, shard_size=args.shard_size,
            image_size=args.image_size, object_set=args.object_set,
            sensor=args.sensor, domain_randomization=args.domain_randomization,
        )
        ray = options_from_args(args)
        shards = render_here
        if ray is not None:  # issue 16: shards on Ray actors, manifest still written here
            import_ray()
            from nesy_maniskill.jobs.ray.data_ray import ray_shard_runner

            shards = ray_shard_runner(ray)
        report = generate(config, args.out, progress=not args.no_progress, shards=shards)
    except ValueError as e:
        raise UserError(f"generate-data: {e}") from None
    print(
        f"{args.out}: {config.scenes} scenes in {config.num_shards} shard(s); rendered "
        f"{report.rendered} in {report.seconds:.1f} s ({report.scenes_per_second:.2f} scenes/s), "
        f"kept {report.skipped_shards} finished shard(s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
