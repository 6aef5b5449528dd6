"""Connecting to Ray: the options a user gives, the runtime env, start and shut down.

A run either joins a cluster (``--address auto`` or ``HOST:PORT``, started beforehand
with ``ray start --head``) or starts a local one sized to its actors. Locally the
workers are processes of this machine with this venv, so the runtime env only passes
the project's import paths (the worktree a user runs from, a test folder) and the
ManiSkill asset variables: cheap, nothing is packaged. On a cluster the workers may be
other machines, so the project folder travels as Ray's ``working_dir`` (the code, the
task/policy/protocol files) and ``MS_ASSET_DIR`` names where each node keeps the
assets; the run folder must be on a file system the nodes share (videos, first frames
and dataset shards are written by the actors).

Ray is shut down at the end only if this process started it.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from nesy_maniskill.errors import UserError

INSTALL_HINT = "pip install nesy-maniskill[ray]"
ASSET_VARIABLES = ("MS_ASSET_DIR", "MS_SKIP_ASSET_DOWNLOAD_PROMPT")
"""Environment variables every actor needs to find ManiSkill's assets without prompting."""
DEFAULT_RECYCLE_EVERY = 100
"""Episodes (or shards) an actor runs before it is replaced: ManiSkill #902, Vulkan
resources leak over long multi-process RGB runs, and a fresh process frees them."""
PROJECT_ROOT = Path(__file__).resolve().parents[3]
WORKING_DIR_EXCLUDES = [".git", ".venv", "runs", "docs/results", "**/__pycache__", "*.sqlite", "*.h5"]
"""What a cluster's ``working_dir`` leaves behind: environments, results and data."""


class RayUnavailable(UserError, RuntimeError):
    """``--backend ray`` without Ray installed (a one-line answer, not a traceback)."""


class RayOptionsError(UserError, ValueError):
    """Bad ``--actors`` / ``--recycle-every`` / ``--address``."""


@dataclass(frozen=True)
class RayOptions:
    """How a run uses Ray. ``actors=None``: the caller's default locally, the cluster's
    CPUs on a cluster; ``recycle_every=None``: never replace a healthy actor."""

    address: str | None = None
    actors: int | None = None
    recycle_every: int | None = DEFAULT_RECYCLE_EVERY

    def __post_init__(self) -> None:
        for name in ("actors", "recycle_every"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise RayOptionsError(f"--{name.replace('_', '-')} must be an integer >= 1, got {v!r}")
        if self.address is not None and not self.address.strip():
            raise RayOptionsError("--address must be 'auto' or HOST:PORT, got an empty string")


def import_ray() -> ModuleType:
    """Ray, or a one-line :class:`RayUnavailable` that says how to install it."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable(
            f"--backend ray needs Ray, which is not installed: {INSTALL_HINT}"
        ) from None
    return ray


def add_arguments(parser: argparse.ArgumentParser, actors_default: str) -> None:
    """The backend flags, shared by ``eval`` and ``generate-data``."""
    g = parser.add_argument_group("backend")
    g.add_argument("--backend", choices=("pool", "ray"), default="pool",
                   help="pool: worker processes on this machine (default); ray: Ray actors")
    g.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                   help="Ray cluster to join ('auto' or HOST:PORT); default: start a local one")
    g.add_argument("--actors", type=int, default=None, metavar="N", help=f"Ray actors (default: {actors_default})")
    g.add_argument("--recycle-every", type=int, default=DEFAULT_RECYCLE_EVERY, metavar="K",
                   help=f"replace each Ray actor after K episodes/shards (default {DEFAULT_RECYCLE_EVERY})")


def options_from_args(args: argparse.Namespace) -> RayOptions | None:
    """The Ray options of parsed ``args``, or None for the process pool."""
    if args.backend != "ray":
        given = [f for f in ("address", "actors") if getattr(args, f) is not None]
        if given:
            raise RayOptionsError(f"--{given[0]} needs --backend ray")
        return None
    return RayOptions(args.address, args.actors, args.recycle_every)


def _local_paths() -> list[str]:
    """This process's import paths outside the interpreter (project and test folders)."""
    prefixes = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    out = []
    for p in sys.path:
        real = os.path.realpath(p or os.curdir)
        if os.path.isdir(real) and not any(real.startswith(pre + os.sep) or real == pre for pre in prefixes):
            if real not in out:
                out.append(real)
    return out


def runtime_env(address: str | None) -> dict[str, Any]:
    """The Ray runtime env of a run (see the module docstring)."""
    env_vars = {k: os.environ[k] for k in ASSET_VARIABLES if k in os.environ}
    if address is None:
        env_vars["PYTHONPATH"] = os.pathsep.join(
            [*_local_paths(), *filter(None, [os.environ.get("PYTHONPATH")])]
        )
        return {"env_vars": env_vars}
    env: dict[str, Any] = {"env_vars": env_vars}
    if (PROJECT_ROOT / "pyproject.toml").is_file():  # a checkout: ship it, files and all
        env["working_dir"] = str(PROJECT_ROOT)
        env["excludes"] = WORKING_DIR_EXCLUDES
    else:  # an installed package: ship the package itself
        env["py_modules"] = [str(Path(__file__).resolve().parents[2])]
    return env


@contextmanager
def connect(options: RayOptions, local_actors: int) -> Iterator[tuple[ModuleType, int]]:
    """Ray connected as ``options`` say, and the number of actors to start.

    A Ray already initialised in this process (a notebook, a test) is used as it is and
    left running; one this call starts (locally or as a client of a cluster) is shut down
    on the way out, Ctrl-C included.
    """
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = dict(
            log_to_driver=True, logging_level=logging.WARNING,
            runtime_env=runtime_env(options.address),
        )
        if options.address is None:  # one CPU per actor, nothing else (no dashboard)
            kwargs.update(num_cpus=options.actors or local_actors, include_dashboard=False)
        else:
            kwargs["address"] = options.address
        ray.init(**kwargs)
        started = True
    try:
        if options.actors is not None:
            n = options.actors
        elif options.address is None and started:
            n = local_actors
        else:
            n = max(1, int(ray.cluster_resources().get("CPU", 1)))
        yield ray, n
    finally:
        if started:
            ray.shutdown()
