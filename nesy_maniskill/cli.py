"""The ``nesy-maniskill`` command line: one entry point, one sub-command per job.

Sub-commands live next to the code they drive and are imported lazily, so
``nesy-maniskill --help`` stays fast and a sub-command pulls in only what it needs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

BENCHMARKS: dict[str, str] = {
    "tasks": "nesy_maniskill.tasks.bench",
    "planner": "nesy_maniskill.planning.bench",
    "perception": "nesy_maniskill.perception.bench",
    "skills": "nesy_maniskill.skills.bench",
    "pomdp": "nesy_maniskill.policies.pomdp.bench",
    "mrf": "nesy_maniskill.symbolic.bench",
    "scaling": "nesy_maniskill.distributed.bench",  # issue 16: process pool vs Ray
}
"""``nesy-maniskill bench NAME`` -> module with ``main(argv) -> int``."""

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("nesy_maniskill.tasks.demo", "render one scene to a PNG and print its goal and true state"),
    "eval": ("nesy_maniskill.eval.evaluate", "run an evaluation protocol and write its report"),
    "report": ("nesy_maniskill.eval.report", "rebuild a run folder's report from its stored results"),
    "theory": ("nesy_maniskill.eval.theory", "measure the paper's theoretical claims on a run folder's episodes"),
    "generate-data": ("nesy_maniskill.perception.learned.generate", "render a scene dataset for the learned translator"),
    "train": ("nesy_maniskill.perception.learned.train", "train the learned translator on a generated dataset"),
}
"""Top-level sub-commands -> (module with ``main(argv) -> int``, help line)."""


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="nesy-maniskill", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_line) in COMMANDS.items():
        sub.add_parser(name, help=help_line, add_help=False)
    bench = sub.add_parser("bench", help=f"run a benchmark: {', '.join(BENCHMARKS)}", add_help=False)
    bench.add_argument("name", nargs="?")
    args, rest = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if args.command == "bench":
        if args.name not in BENCHMARKS:
            parser.error(f"unknown benchmark {args.name!r}; valid choices: {list(BENCHMARKS)}")
        module = BENCHMARKS[args.name]
    else:
        module = COMMANDS[args.command][0]
    return int(importlib.import_module(module).main(rest) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
