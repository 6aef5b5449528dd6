"""``generate-data --backend ray``: dataset shards rendered by Ray actors.

The dataset is :mod:`nesy_maniskill.perception.learned.dataset`'s, unchanged: the driver
(:func:`~nesy_maniskill.perception.learned.dataset.generate`) decides which shards are
missing and writes the manifest once at the end; each actor builds the one env
(:func:`~nesy_maniskill.perception.learned.dataset.make_env`) and renders whole shards
with :func:`~nesy_maniskill.perception.learned.dataset.render_shard`, each written to a
temporary file of its own and renamed when complete, so a killed actor leaves no
half shard that a rerun would take for finished. On a cluster the dataset folder must
be on a file system every node shares.

A shard whose actor dies is rendered again on a fresh actor; if that one dies too, or
rendering raises, the other shards still finish and :class:`ShardsFailed` names the
failed ones (the manifest stays incomplete; rerunning renders only what is missing).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from nesy_maniskill.jobs.ray.actors import Fifo, run_on_actors
from nesy_maniskill.jobs.ray.cluster import RayOptions, connect
from nesy_maniskill.perception.learned.dataset import (
    GenerationConfig,
    ShardRunner,
    make_env,
    render_shard,
    shard_name,
    shard_range,
)


class ShardsFailed(ValueError):
    """Some shards could not be rendered (the message names them and why)."""


class ShardActor:
    """One env for all the shards this actor renders."""

    def __init__(self, config: GenerationConfig) -> None:
        os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
        self.config = config
        self.env: Any = None

    def render(self, out: str, k: int) -> int:
        if self.env is None:
            self.env = make_env(self.config)
        render_shard(self.env, self.config, Path(out), k)
        return len(shard_range(self.config, k))

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None


def ray_shard_runner(
    options: RayOptions, local_actors: int | None = None,
    on_dispatch: Callable[[int, int, Any], None] | None = None,
) -> ShardRunner:
    """A :data:`~nesy_maniskill.perception.learned.dataset.ShardRunner` on Ray actors
    (``local_actors``: those of a local Ray, default one per CPU of this machine;
    ``on_dispatch``: :func:`~nesy_maniskill.jobs.ray.actors.run_on_actors`' test hook)."""

    def run(config: GenerationConfig, out: Path, todo: list[int], advance: Callable[[int], None]) -> None:
        failed: list[str] = []
        target = os.path.abspath(out)
        with connect(options, local_actors or os.cpu_count() or 1) as (ray, n):
            remote = ray.remote(num_cpus=1, max_restarts=0)(ShardActor)
            run_on_actors(
                Fifo(todo),
                spawn=lambda: remote.remote(config),
                submit=lambda actor, k: actor.render.remote(target, k),
                on_result=lambda k, scenes: advance(scenes),
                on_failure=lambda k, reason, died: failed.append(f"shard {k} ({reason})"),
                actors=min(n, len(todo)),
                recycle_every=options.recycle_every,
                on_dispatch=on_dispatch,
            )
        for k in todo:  # temporary files of writers that died (finished shards were renamed)
            for tmp in Path(target).glob(f"{shard_name(k).removesuffix('.h5')}.*.partial"):
                tmp.unlink(missing_ok=True)
        if failed:
            raise ShardsFailed(
                f"{len(failed)} shard(s) not rendered: {'; '.join(failed)}; rerun to render what is missing"
            )

    return run
