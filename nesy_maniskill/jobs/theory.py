"""``nesy-maniskill theory RUN_DIR``: the paper's theoretical claims measured on a run
folder's episodes (:mod:`nesy_maniskill.eval.theory`), written as ``theory.md`` and
``theory.json`` there."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nesy_maniskill.eval import theory
from nesy_maniskill.eval.store import load_run
from nesy_maniskill.eval.theory import figures, findings, measure, stored
from nesy_maniskill.jobs.cli import plain


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nesy-maniskill theory", description=plain(theory.__doc__.splitlines()[0]))
    parser.add_argument("run_dir", type=Path, help="run folder holding results.sqlite")
    parser.add_argument("--json", metavar="PATH", type=Path, help="also write the measurements here")
    args = parser.parse_args(argv)
    try:
        run = load_run(args.run_dir)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    result = measure(run.rows, run.protocol)
    made = figures(result, args.run_dir / "figures")
    text = "\n".join(["# Theory experiments", "", *(f"- {line}" for line in findings(result)), ""]
                     + [f"![{caption}](figures/{name})\n\n*{caption}*\n" for name, caption in made])
    (args.run_dir / "theory.md").write_text(text)
    out = stored(result)
    (args.run_dir / "theory.json").write_text(json.dumps(out, indent=2))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    print(text)
    print(f"\nwritten: {args.run_dir / 'theory.md'}, {args.run_dir / 'theory.json'}")
    return 0
