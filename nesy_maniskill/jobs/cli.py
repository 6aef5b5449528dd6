"""The nesy-maniskill command line: one entry point, one sub-command per job.

Sub-commands live in this application layer (:mod:`nesy_maniskill.jobs`), one module
each beside this one, and are imported lazily, so ``nesy-maniskill --help`` stays fast
and a sub-command pulls in only what it needs. Every sub-command reports a mistake the
user can fix by raising a :class:`~nesy_maniskill.errors.UserError`; :func:`main` turns
it into one line on stderr and its exit status (2, as argparse does for bad arguments;
130 for a run stopped by Ctrl-C, as shells report SIGINT).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

from nesy_maniskill.errors import RunInterrupted, UserError

BENCHMARKS: dict[str, str] = {
    name: f"nesy_maniskill.jobs.bench.{name}"
    for name in ("tasks", "planner", "perception", "skills", "placement", "pomdp", "mrf", "scaling")
}
"""``nesy-maniskill bench NAME`` -> module with ``main(argv) -> int``."""

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("nesy_maniskill.jobs.demo", "render one scene to a PNG and print its goal and true state"),
    "eval": ("nesy_maniskill.jobs.eval", "run an evaluation protocol and write its report"),
    "report": ("nesy_maniskill.jobs.report", "rebuild a run folder's report from its stored results"),
    "theory": ("nesy_maniskill.jobs.theory", "measure the paper's theoretical claims on a run folder's episodes"),
    "generate-data": ("nesy_maniskill.jobs.generate_data", "render a scene dataset for the learned translator"),
    "train": ("nesy_maniskill.jobs.train", "train the learned translator, or a baseline (--model ltn|predinet), on a generated dataset"),
    "train-rgbd": ("nesy_maniskill.jobs.train_rgbd", "fine-tune the sensor-only learned-rgbd translator"),
}
"""Top-level sub-commands -> (module with ``main(argv) -> int``, help line)."""


_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")


def plain(text: str) -> str:
    """Docstring text as ``--help`` shows it: the reST markup of docstrings (double
    backticks, ``:mod:`x``` roles, ``~`` showing a name's last part as Sphinx does)
    stripped, since argparse prints text as it is."""
    def role(m: re.Match) -> str:
        return m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2)

    return _ROLE.sub(role, text).replace("``", "")


def _parser() -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    parser = argparse.ArgumentParser(prog="nesy-maniskill", description=plain(__doc__.splitlines()[0]))
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_line) in COMMANDS.items():
        sub.add_parser(name, help=help_line, add_help=False)
    bench = sub.add_parser(
        "bench", help=f"run a benchmark: {', '.join(BENCHMARKS)}", add_help=False,
        description="Run one benchmark; 'nesy-maniskill bench NAME --help' shows its options.",
    )
    bench.add_argument("name", nargs="?", metavar="NAME", help=f"one of: {', '.join(BENCHMARKS)}")
    return parser, bench


def _module(argv: list[str]) -> tuple[str, list[str]] | int:
    """The sub-command's module and its arguments, or an exit status after printing help."""
    parser, bench = _parser()
    args, rest = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if args.command != "bench":
        return COMMANDS[args.command][0], rest
    if args.name is None and {"-h", "--help"} & set(rest):
        bench.print_help()
        return 0
    if args.name is None:
        bench.error(f"name a benchmark; valid choices: {list(BENCHMARKS)}")
    if args.name not in BENCHMARKS:
        bench.error(f"unknown benchmark {args.name!r}; valid choices: {list(BENCHMARKS)}")
    return BENCHMARKS[args.name], rest


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    chosen = _module(argv)
    if isinstance(chosen, int):
        return chosen
    module, rest = chosen
    try:
        return int(importlib.import_module(module).main(rest) or 0)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:  # a command without a resume message of its own (eval has one)
        print("interrupted", file=sys.stderr)
        return RunInterrupted.exit_status


if __name__ == "__main__":
    raise SystemExit(main())
