"""``nesy-maniskill eval --protocol eval/smoke.yaml [--workers N] [--out runs/NAME] [--backend ray]``.

Runs every episode of a protocol that its run folder does not hold yet, writing each
row the moment it ends, then rebuilds the report there and prints the summary table.
Re-running the same command resumes a killed run; so does a changed protocol, which runs
only the episodes whose specs have no stored row yet (an added policy, a re-tuned one;
see :func:`nesy_maniskill.eval.store.open_run`). One ``eval`` at a time holds a
run folder (:mod:`nesy_maniskill.eval.lock`). Mistakes (a bad protocol or option, a
busy folder) and Ctrl-C end with one line on stderr (:mod:`nesy_maniskill.errors`).

The episodes run on the process pool (:mod:`nesy_maniskill.eval.pool`) or on Ray actors
(:mod:`nesy_maniskill.distributed.eval_ray`); either way this driver alone writes the
store, and the backend is not part of the config hash, so a run resumes on either.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from nesy_maniskill.distributed.cluster import RayOptions, import_ray, options_from_args
from nesy_maniskill.distributed.cluster import add_arguments as add_backend_arguments
from nesy_maniskill.errors import RunInterrupted, UserError
from nesy_maniskill.eval.identity import job_hashes
from nesy_maniskill.eval.lock import run_lock
from nesy_maniskill.eval.pool import DEFAULT_EPISODE_FN, EpisodeFn, RunContext, run_jobs
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.provenance import realise
from nesy_maniskill.eval.store import DB_NAME, EpisodeRow, ResultStore, open_run, versions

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
    ray: RayOptions | None = None,
) -> RunOutcome:
    """Run the protocol's missing episodes into ``out`` and (re)build the report there.

    ``ray``: run them on Ray actors instead of the process pool (``workers`` is then the
    number of actors of a local Ray, unless ``ray.actors`` says otherwise).

    Everything the user gave is checked before anything is written, so a refused run
    leaves no run folder behind.
    """
    from nesy_maniskill.eval.report import build_report  # scipy: seconds, not for --help

    t0 = time.perf_counter()
    protocol = realise(protocol)
    if ray is not None:
        import_ray()  # no Ray: a one-line error before the run folder exists
    out = Path(out)
    workers = protocol.workers if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise UserError(f"--workers must be an integer >= 0 (0: run in this process), got {workers!r}")
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; it must name a run folder (new or from an earlier run)")
    protocol.check_runnable()
    if protocol.object_set == "auto" and episode_fn == DEFAULT_EPISODE_FN:
        from nesy_maniskill.tasks.objects import resolve_object_set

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
            if ray is None:
                run_jobs(jobs, on_row, ctx, workers=workers, episode_fn=episode_fn)
            else:  # issue 16: the same rows, stored by the same on_row, from Ray actors
                from nesy_maniskill.distributed.eval_ray import run_jobs_ray

                run_jobs_ray(jobs, on_row, ctx, ray, episode_fn=episode_fn, local_actors=max(workers, 1))
        finally:
            bar.close()
    missing = [str(d) for j in jobs if (d := ctx.video_dir(j)) is not None and not d.exists()]
    rep = build_report(out) if report else None
    return RunOutcome(out, len(jobs), len(done), errors, time.perf_counter() - t0, missing, rep)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="nesy-maniskill eval",
        description="run an evaluation protocol (resumable) and write its report",
    )
    parser.add_argument("--protocol", required=True, type=Path, help="protocol YAML, e.g. eval/smoke.yaml")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (0: run in this process); default: the protocol's")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default: runs/<protocol name>)")
    parser.add_argument("--retry-errors", action="store_true", help="run crashed episodes again")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_arguments(parser, actors_default="--workers, or the protocol's workers; a cluster's CPUs")
    args = parser.parse_args(argv)
    from nesy_maniskill.eval.tables import cell_table, text_table

    protocol = Protocol.load(args.protocol)
    out = args.out or Path("runs") / protocol.name
    try:
        result = evaluate(protocol, out, args.workers, retry_errors=args.retry_errors,
                          progress=not args.no_progress, ray=options_from_args(args))
    except KeyboardInterrupt:
        raise RunInterrupted(_interrupted(protocol, out)) from None
    assert result.report is not None
    print(text_table(*cell_table(result.report.cells)))
    for warning in result.report.summary.get("warnings", []):
        print(warning, file=sys.stderr)
    print(f"\n{result.ran} episodes run, {result.skipped} already stored, {result.errors} crashed; "
          f"wall time {result.wall_s:.1f} s")
    if result.missing_videos:
        print(f"warning: {len(result.missing_videos)} requested videos were not recorded (the episode "
              "function ignores its request's video_dir)", file=sys.stderr)
    print(f"report: {out / 'report.md'}  {out / 'report.html'}  {out / 'summary.json'}")
    return 0


def _interrupted(protocol: Protocol, out: Path) -> str:
    """What Ctrl-C leaves: the episodes stored so far, and how to go on."""
    stored, jobs = 0, job_hashes(realise(protocol).jobs())  # as evaluate saw them
    if (out / DB_NAME).is_file():
        with ResultStore(out / DB_NAME) as store:
            stored = store.count(jobs)
    return (f"interrupted: {stored} of {len(jobs)} episodes are stored in {out}; "
            "run the same command again to resume")
