"""Evaluating a protocol (``nesy-maniskill eval``, :mod:`nesy_maniskill.jobs.eval`).

:func:`evaluate` runs every episode of a protocol that its run folder does not hold yet,
writing each row the moment it ends, then rebuilds the report there.
Re-running the same command resumes a killed run; so does a changed protocol, which runs
only the episodes whose specs have no stored row yet (an added policy, a re-tuned one;
see :func:`nesy_maniskill.eval.store.open_run`). One ``eval`` at a time holds a
run folder (:mod:`nesy_maniskill.eval.lock`). Mistakes (a bad protocol or option, a
busy folder) raise a :class:`~nesy_maniskill.errors.UserError`.

The episodes run on a backend (:mod:`nesy_maniskill.eval.backends`: the process pool,
or a registered one such as Ray's); either way this driver alone writes the store, and
the backend is not part of the config hash, so a run resumes on any.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from nesy_maniskill.errors import UserError
from nesy_maniskill.eval.backends import DEFAULT_BACKEND, Backend, make_backend
from nesy_maniskill.eval.identity import job_hashes
from nesy_maniskill.eval.lock import run_lock
from nesy_maniskill.eval.pool import DEFAULT_EPISODE_FN, EpisodeFn, RunContext
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.provenance import realise
from nesy_maniskill.eval.store import EpisodeRow, open_run, versions

if TYPE_CHECKING:
    from nesy_maniskill.eval.report import Report


@dataclass(frozen=True)
class RunOutcome:
    out: Path
    ran: int  # episodes run by this call
    skipped: int  # episodes of the protocol already in the store
    errors: int  # crashed episodes among those run now
    wall_s: float
    missing_videos: list[str]  # requested recordings the episode function did not write
    report: Report | None


def evaluate(
    protocol: Protocol,
    out: str | Path,
    workers: int | None = None,
    episode_fn: str | EpisodeFn = DEFAULT_EPISODE_FN,
    retry_errors: bool = False,
    progress: bool = True,
    report: bool = True,
    backend: str | Backend = DEFAULT_BACKEND,
) -> RunOutcome:
    """Run the protocol's missing episodes into ``out`` and (re)build the report there.

    ``backend``: where the episodes run, a registered name (``"pool"``, the default) or a
    backend object (:mod:`nesy_maniskill.eval.backends`); ``workers`` is handed to it (for
    Ray: the number of actors of a local Ray, unless its options say otherwise).

    Everything the user gave is checked before anything is written, so a refused run
    leaves no run folder behind.
    """
    from nesy_maniskill.eval.report import build_report  # scipy: seconds, not for --help

    t0 = time.perf_counter()
    protocol = realise(protocol)
    try:
        runner = make_backend(backend)
    except ValueError as e:  # an unknown name
        raise UserError(f"--backend: {e}") from None
    runner.check()  # e.g. no Ray: a one-line error before the run folder exists
    out = Path(out)
    workers = protocol.workers if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise UserError(f"--workers must be an integer >= 0 (0: run in this process), got {workers!r}")
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; it must name a run folder (new or from an earlier run)")
    protocol.check_runnable()
    if protocol.object_set == "auto" and episode_fn == DEFAULT_EPISODE_FN:
        from nesy_maniskill.tasks.assets import resolve_object_set

        resolve_object_set("auto")  # a missing-YCB warning here, once; the workers inherit its silence
    with run_lock(out), open_run(out, protocol) as store:
        all_jobs = protocol.jobs()
        hashes = job_hashes(all_jobs)
        if retry_errors:
            store.delete_errors(hashes)
        stored = store.rows(hashes)
        done = {r.key for r in stored}
        jobs = [j for j in all_jobs if j.key not in done]
        ctx = RunContext(protocol.config_hash, versions(), str(out / "videos"), str(out / "frames"))
        wins, seen, errors = sum(r.success for r in stored), len(stored), 0
        bar = tqdm(total=len(all_jobs), initial=len(done), desc=protocol.name, unit="ep",
                   disable=not progress, dynamic_ncols=True)

        def on_row(row: EpisodeRow) -> None:
            nonlocal wins, seen, errors
            store.add(row)
            wins, seen, errors = wins + row.success, seen + 1, errors + (row.error is not None)
            bar.set_postfix_str(f"success {wins}/{seen}" + (f", {errors} crashed" if errors else ""), refresh=False)
            bar.update(1)

        try:
            runner.run(jobs, on_row, ctx, workers, episode_fn)
        finally:
            bar.close()
    missing = [str(d) for j in jobs if (d := ctx.video_dir(j)) is not None and not d.exists()]
    rep = build_report(out) if report else None
    return RunOutcome(out, len(jobs), len(done), errors, time.perf_counter() - t0, missing, rep)
