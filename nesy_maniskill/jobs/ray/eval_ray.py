"""Evaluation episodes on Ray actors: the process pool's work, on a cluster.

Everything an episode needs is the pool's: the actor runs
:func:`nesy_maniskill.eval.pool.run_one` (an exception becomes an error row, the cache
of built worlds is closed after a crash) with the run's
:class:`~nesy_maniskill.eval.pool.RunContext` (where videos and first frames go), and
jobs come from the pool's (task, robot) groups, so an actor keeps reusing the env it
built. The driver (:func:`nesy_maniskill.eval.evaluate.evaluate`) stores each row as
it arrives, as it does for the pool; the backend does not enter the config hash, so a
run folder resumes on either backend. :class:`RayBackend` is the backend ``eval`` asks
for by name (``ray``, registered through the ``nesy_maniskill.backends`` entry point of
this project's pyproject, :mod:`nesy_maniskill.eval.backends`); ``eval``'s command line
builds it with the user's :class:`~nesy_maniskill.jobs.ray.cluster.RayOptions`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from nesy_maniskill.eval.backends import register_backend
from nesy_maniskill.eval.pool import (
    DEFAULT_EPISODE_FN,
    EpisodeFn,
    JobGroups,
    RunContext,
    close_cache,
    job_group,
    resolve_episode_fn,
    run_one,
)
from nesy_maniskill.eval.protocol import Job
from nesy_maniskill.eval.store import EpisodeRow
from nesy_maniskill.jobs.ray.actors import run_on_actors
from nesy_maniskill.jobs.ray.cluster import RayOptions, connect, import_ray


class EpisodeActor:
    """A long-lived worker: one episode function, one cache of built worlds (see
    :mod:`nesy_maniskill.eval.pool`), as many episodes as the driver sends."""

    def __init__(self, fn_ref: str | EpisodeFn, ctx: RunContext) -> None:
        self.fn = resolve_episode_fn(fn_ref)
        self.ctx = ctx
        self.cache: dict = {}

    def run(self, job: Job) -> EpisodeRow:
        return run_one(job, self.fn, self.cache, self.ctx)

    def close(self) -> None:
        close_cache(self.cache)


def _absolute(ctx: RunContext) -> RunContext:
    """Paths that mean the same on an actor whose working directory is elsewhere."""
    def absolute(p: str | None) -> str | None:
        return None if p is None else os.path.abspath(p)

    return replace(ctx, video_root=absolute(ctx.video_root), frame_root=absolute(ctx.frame_root))


def run_jobs_ray(
    jobs: Sequence[Job],
    on_row: Callable[[EpisodeRow], None],
    ctx: RunContext,
    options: RayOptions,
    episode_fn: str | EpisodeFn = DEFAULT_EPISODE_FN,
    local_actors: int = 1,
    on_dispatch: Callable[[Job, int, Any], None] | None = None,
) -> None:
    """Run ``jobs`` on Ray actors, handing each row to ``on_row`` as it arrives.

    ``local_actors`` is the number of actors (and CPUs) of a local Ray started here when
    ``options.actors`` is unset; ``on_dispatch`` is :func:`run_on_actors`' test hook.
    An actor that dies twice on one job leaves an error row naming the reason.
    """
    if not jobs:
        return
    resolve_episode_fn(episode_fn)  # fail here, not once per actor
    ctx = _absolute(ctx)
    started: dict[tuple, float] = {}
    with connect(options, local_actors) as (ray, n):
        remote = ray.remote(num_cpus=1, max_restarts=0)(EpisodeActor)

        def submit(actor: Any, job: Job) -> Any:
            started[job.key] = time.perf_counter()
            return actor.run.remote(job)

        def on_failure(job: Job, reason: str, died: bool) -> None:
            message = f"Ray actor failed while running this episode ({reason})"
            detail = (
                f"{message}.\nNo Python traceback from the episode: the actor process died "
                "(ray.kill, the OOM killer, a crash in native code) or Ray failed the call.\n"
                if died else f"{message}.\n"
            )
            on_row(EpisodeRow.from_error(
                job, message, detail, time.perf_counter() - started.get(job.key, time.perf_counter()),
                ctx.config_hash, ctx.versions,
            ))

        run_on_actors(
            JobGroups(jobs),
            spawn=lambda: remote.remote(episode_fn, ctx),
            submit=submit,
            on_result=lambda job, row: on_row(row),
            on_failure=on_failure,
            actors=min(n, len(jobs)),
            recycle_every=options.recycle_every,
            group_of=job_group,
            on_dispatch=on_dispatch,
        )


@register_backend("ray")
@dataclass(frozen=True)
class RayBackend:
    """``--backend ray``: the run's episodes on Ray actors (``workers``: the actors of a
    local Ray when ``options.actors`` is unset)."""

    options: RayOptions = RayOptions()

    def check(self) -> None:
        import_ray()

    def run(self, jobs: Sequence[Job], on_row: Callable[[EpisodeRow], None], ctx: RunContext,
            workers: int, episode_fn: str | EpisodeFn) -> None:
        run_jobs_ray(jobs, on_row, ctx, self.options, episode_fn=episode_fn, local_actors=max(workers, 1))
