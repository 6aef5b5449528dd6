"""``nesy-maniskill eval --protocol eval/smoke.yaml [--workers N] [--out runs/NAME] [--backend ray]``.

Runs every episode of a protocol that its run folder does not hold yet
(:func:`nesy_maniskill.eval.evaluate.evaluate`: resumable, one ``eval`` per run folder),
then prints the report's summary table. Mistakes (a bad protocol or option, a busy or
impossible run folder) end with one line on stderr and exit status 2; Ctrl-C ends with
one line saying what is stored and exit status 130 (:mod:`nesy_maniskill.errors`).
``--backend ray`` runs the episodes on Ray actors (:mod:`nesy_maniskill.jobs.ray`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nesy_maniskill.errors import RunInterrupted
from nesy_maniskill.eval.backends import DEFAULT_BACKEND, Backend
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.identity import job_hashes
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.provenance import realise
from nesy_maniskill.eval.store import DB_NAME, ResultStore
from nesy_maniskill.jobs.ray.cluster import add_arguments as add_backend_arguments
from nesy_maniskill.jobs.ray.cluster import options_from_args


def backend_from_args(args: argparse.Namespace) -> str | Backend:
    """The backend the flags name: the process pool, or Ray actors with their options."""
    options = options_from_args(args)
    if options is None:
        return DEFAULT_BACKEND
    from nesy_maniskill.jobs.ray.eval_ray import RayBackend

    return RayBackend(options)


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
                          progress=not args.no_progress, backend=backend_from_args(args))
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
