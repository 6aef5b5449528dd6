"""Running episodes: in this process, or in a pool of worker processes.

Building a ManiSkill env costs seconds and resetting it milliseconds, so each worker keeps
one ``cache`` dict for its whole life and the episode function (by default
:func:`nesy_maniskill.eval.runner.run_episode`) reuses the worlds it builds there (envs
and perceivers). Everything else an episode needs travels in its
:class:`~nesy_maniskill.eval.episode.EpisodeRequest`: the spec, and where its video and
first frame go. To make that reuse count, jobs are grouped by (task, robot): a
worker takes the next job of the group it already works on, and only moves to another
group (the one fewest workers hold, then the largest) when its own is done.

Crashes never stop a run. An exception from the episode function becomes an error row
with its traceback (and the worker's cache is closed and emptied, because an env that
crashed mid-skill is in no state to be reused); a worker process that dies (a segfault
in the simulator, ``os._exit``, the OOM killer) becomes an error row for the episode it
was running, and a fresh worker takes its place. Workers are started with the ``spawn``
method: the simulator's threads and GPU/Vulkan state do not survive ``fork``.

``KeyboardInterrupt`` / ``SystemExit`` raised by the episode function in this process
are not crashes of an episode but a stop of the run, and propagate; workers ignore
SIGINT, so Ctrl-C stops the main process, which then stops them.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import signal
import time
import traceback
import warnings
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from nesy_maniskill.eval.episode import EpisodeRequest, EpisodeResult
from nesy_maniskill.eval.protocol import Job
from nesy_maniskill.eval.store import EpisodeRow

EpisodeFn = Callable[[EpisodeRequest, dict], EpisodeResult]
"""An episode function: a request and the worker's cache of built worlds in, a result out."""
DEFAULT_EPISODE_FN = "nesy_maniskill.eval.runner:run_episode"


def resolve_episode_fn(fn: str | EpisodeFn) -> EpisodeFn:
    """A callable, or ``"module:function"`` imported (how workers receive the default)."""
    if callable(fn):
        return fn
    module, sep, name = str(fn).partition(":")
    if not sep or not module or not name:
        raise ValueError(f"episode function must be a callable or 'module:function', got {fn!r}")
    target = importlib.import_module(module)
    for part in name.split("."):
        target = getattr(target, part)
    if not callable(target):
        raise TypeError(f"{fn!r} is not callable")
    return target


@dataclass(frozen=True)
class RunContext:
    """What every row of a run carries besides the episode's own results."""

    config_hash: str
    versions: Mapping[str, str]
    video_root: str | None = None  # where recorded episodes go (one folder each)
    frame_root: str | None = None  # where the first frames of trial-0 episodes go

    def video_dir(self, job: Job) -> Path | None:
        if not job.record_video or self.video_root is None:
            return None
        return Path(self.video_root) / episode_name(job)

    def frame_path(self, job: Job) -> Path | None:
        """Trial 0 of every cell and policy keeps its first frame (for the pipeline figure)."""
        if job.trial != 0 or self.frame_root is None:
            return None
        return Path(self.frame_root) / f"{episode_name(job)}.npz"

    def request(self, job: Job) -> EpisodeRequest:
        """What the episode function is asked to do for ``job``."""
        return EpisodeRequest(job.spec, video_dir=self.video_dir(job), frame_path=self.frame_path(job))


def episode_name(job: Job) -> str:
    return episode_stem(job.spec.task, job.spec.robot, job.label, job.spec.seed)


def episode_stem(task: str, robot: str, label: str, seed: int) -> str:
    """The file name (without suffix) of an episode's video folder and first frame."""
    return f"{task}-{robot}-{label}-seed{seed}"


def close_cache(cache: dict) -> None:
    """Close everything in a worker's cache that can be closed (envs, recorders), then empty it."""
    def close(value: Any) -> None:
        if isinstance(value, Mapping):
            for v in value.values():
                close(v)
        elif callable(getattr(value, "close", None)):
            try:
                value.close()
            except Exception as e:  # a crashed env may fail to close; the cache is dropped anyway
                warnings.warn(f"closing {type(value).__name__} after a crash failed: {e}", stacklevel=2)

    close(cache)
    cache.clear()


def run_one(job: Job, fn: EpisodeFn, cache: dict, ctx: RunContext) -> EpisodeRow:
    """Run one episode; an exception becomes an error row (see module doc)."""
    t0 = time.perf_counter()
    try:
        result = fn(ctx.request(job), cache)
        if not isinstance(result, EpisodeResult):
            raise TypeError(f"episode function returned {type(result).__name__}, not EpisodeResult")
        return EpisodeRow.from_result(job, result, ctx.config_hash, ctx.versions)
    except Exception as e:
        close_cache(cache)
        return EpisodeRow.from_error(
            job, f"{type(e).__name__}: {e}", traceback.format_exc(), time.perf_counter() - t0,
            ctx.config_hash, ctx.versions,
        )


# ---------------------------------------------------------------------- scheduling
class JobGroups:
    """Pending jobs grouped by (task, robot), in protocol order within each group."""

    def __init__(self, jobs: Iterable[Job]) -> None:
        self.groups: dict[tuple[str, str], deque[Job]] = {}
        for job in jobs:
            self.groups.setdefault((job.spec.task, job.spec.robot), deque()).append(job)
        self.held: Counter[tuple[str, str]] = Counter()

    def __bool__(self) -> bool:
        return any(self.groups.values())

    def take(self, current: tuple[str, str] | None) -> Job | None:
        """The next job for a worker that holds the env of group ``current``."""
        if current is not None and self.groups.get(current):
            return self.groups[current].popleft()
        left = [g for g, q in self.groups.items() if q]
        if not left:
            return None
        group = min(left, key=lambda g: (self.held[g], -len(self.groups[g])))
        if current is not None:
            self.held[current] -= 1
        self.held[group] += 1
        return self.groups[group].popleft()

    def put_back(self, job: Job) -> None:
        self.groups[(job.spec.task, job.spec.robot)].appendleft(job)


def job_group(job: Job) -> tuple[str, str]:
    return (job.spec.task, job.spec.robot)


# ---------------------------------------------------------------------- workers
def _worker_main(conn: Connection, fn_ref: str | EpisodeFn, ctx: RunContext) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    fn = resolve_episode_fn(fn_ref)
    cache: dict = {}
    try:
        while True:
            try:
                job = conn.recv()
            except EOFError:
                return
            if job is None:
                return
            row = run_one(job, fn, cache, ctx)
            try:
                conn.send(row)
            except OSError:  # the main process is gone
                return
    finally:
        close_cache(cache)


class _Worker:
    def __init__(self, ctx_mp: Any, fn_ref: str | EpisodeFn, ctx: RunContext) -> None:
        self.conn, child = ctx_mp.Pipe(duplex=True)
        self.proc = ctx_mp.Process(target=_worker_main, args=(child, fn_ref, ctx), daemon=True)
        self.proc.start()
        child.close()
        self.job: Job | None = None
        self.group: tuple[str, str] | None = None
        self.started = 0.0

    def give(self, job: Job) -> None:
        self.conn.send(job)
        self.job, self.group, self.started = job, job_group(job), time.perf_counter()

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.terminate()
        self.proc.join(timeout=5)
        self.conn.close()


def _death_row(w: _Worker, ctx: RunContext) -> EpisodeRow:
    assert w.job is not None
    w.proc.join(timeout=5)
    code = w.proc.exitcode
    how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
    message = f"worker process {w.proc.pid} died ({how}) while running this episode"
    detail = (
        f"{message}.\nNo Python traceback: the process ended without raising (a crash in native "
        "code, os._exit, SystemExit or the OOM killer); its own output went to the run's stderr.\n"
    )
    return EpisodeRow.from_error(
        w.job, message, detail, time.perf_counter() - w.started, ctx.config_hash, ctx.versions
    )


def run_jobs(
    jobs: Sequence[Job],
    on_row: Callable[[EpisodeRow], None],
    ctx: RunContext,
    workers: int = 1,
    episode_fn: str | EpisodeFn = DEFAULT_EPISODE_FN,
) -> None:
    """Run ``jobs`` and hand each finished row to ``on_row`` as soon as it exists.

    ``workers=0`` runs in this process (one cache, no isolation from crashes of native
    code); ``workers>=1`` starts that many spawned worker processes (never more than
    there are jobs). ``episode_fn`` is a callable importable by name (workers receive it
    by reference) or ``"module:function"``.
    """
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    fn = resolve_episode_fn(episode_fn)  # fail here, not once per worker
    groups = JobGroups(jobs)
    if workers == 0:
        cache: dict = {}
        try:
            current = None
            while (job := groups.take(current)) is not None:
                current = job_group(job)
                on_row(run_one(job, fn, cache, ctx))
        finally:
            close_cache(cache)
        return
    _run_pool(groups, on_row, ctx, min(workers, len(jobs)), episode_fn)


def _run_pool(
    groups: JobGroups, on_row: Callable[[EpisodeRow], None], ctx: RunContext, n: int,
    fn_ref: str | EpisodeFn,
) -> None:
    ctx_mp = mp.get_context("spawn")
    pool: list[_Worker] = []

    def feed(w: _Worker) -> bool:
        """Give ``w`` its next job; False when there is none (then ``w`` is told to stop)."""
        while (job := groups.take(w.group)) is not None:
            try:
                w.give(job)
                return True
            except OSError:  # died before it got the job: the job did not start
                groups.put_back(job)
                w.kill()
                pool[pool.index(w)] = w = _Worker(ctx_mp, fn_ref, ctx)
        w.job = None
        w.stop()
        return False

    try:
        for _ in range(n):
            w = _Worker(ctx_mp, fn_ref, ctx)
            pool.append(w)
            feed(w)
        while busy := [w for w in pool if w.job is not None]:
            by_handle: dict[Any, _Worker] = {}
            for w in busy:
                by_handle[w.conn] = w
                by_handle[w.proc.sentinel] = w
            ready = {id(by_handle[h]): by_handle[h] for h in wait(list(by_handle))}
            for w in ready.values():
                try:
                    row = w.conn.recv() if w.conn.poll() else None
                except (EOFError, OSError):
                    row = None
                if row is not None:
                    on_row(row)
                    feed(w)
                    continue
                # no result: the process exited, or closed its end of the pipe while dying
                on_row(_death_row(w, ctx))
                group = w.group
                w.kill()
                fresh = _Worker(ctx_mp, fn_ref, ctx)
                fresh.group = group
                pool[pool.index(w)] = fresh
                feed(fresh)
    finally:
        for w in pool:
            w.stop()
        deadline = time.monotonic() + 10
        for w in pool:
            w.proc.join(timeout=max(0.0, deadline - time.monotonic()))
            w.kill()
