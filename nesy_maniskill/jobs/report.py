"""``nesy-maniskill report RUN_DIR``: rebuild a run folder's report from its results store
(:func:`nesy_maniskill.eval.report.build_report`) and print its summary table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nesy_maniskill.eval.report import REFERENCE, build_report
from nesy_maniskill.eval.tables import cell_table, text_table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="nesy-maniskill report", description="rebuild a run folder's report from its results store"
    )
    parser.add_argument("run_dir", type=Path, help="run folder holding results.sqlite")
    parser.add_argument("--reference", default=REFERENCE, help="policy label compared against the others")
    args = parser.parse_args(argv)
    try:
        report = build_report(args.run_dir, args.reference)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(text_table(*cell_table(report.cells)))
    for warning in report.summary.get("warnings", []):
        print(warning, file=sys.stderr)
    print(f"\nreport: {args.run_dir / 'report.md'}, {args.run_dir / 'report.html'}, {args.run_dir / 'summary.json'}")
    return 0


