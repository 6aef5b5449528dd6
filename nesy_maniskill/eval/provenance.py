"""What a run was made with: the realised object set and the git commit of the code.

``object_set: auto`` builds YCB models where they are installed and primitive stand-ins
where not, so the same protocol file means different scenes on different machines. A
run therefore *realises* its protocol first: the set actually built is written into
the stored protocol (and so into its config hash) and into every episode spec, so a
run started without the YCB models is not resumed by a machine that has them (none of
its rows counts there: their specs name the other set), and no worker falls back on its own. The commit goes with every row (in its
versions) so the report can warn when one run mixes code from several commits.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterable
from dataclasses import replace
from functools import cache
from pathlib import Path

from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.protocol_parts import ProtocolError

COMMIT_KEY = "git_commit"
"""Key of the commit in each row's versions; "unknown" outside a git checkout."""


def realise(protocol: Protocol) -> Protocol:
    """``protocol`` with the object set this machine builds for it filled in."""
    from nesy_maniskill.tasks.assets import resolve_object_set

    try:
        return replace(protocol, realised_object_set=resolve_object_set(protocol.object_set))
    except FileNotFoundError as e:
        raise ProtocolError(f"protocol {protocol.name!r}: {e}") from None


@cache
def git_commit() -> str:
    """The commit of the checkout this package runs from, ``+dirty`` when tracked files
    differ from it, or ``unknown`` (an installed wheel, no git)."""
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return "unknown"
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty else "")


def _short(commit: str) -> str:
    head, _, dirty = commit.partition("+")
    return head[:12] + (f"+{dirty}" if dirty else "")


def mixed_commits_warning(commits: Iterable[str]) -> str | None:
    """A one-line warning when the rows of one run come from more than one commit."""
    seen = sorted({c for c in commits if c})
    if len(seen) < 2:
        return None
    return (
        f"Warning: this run mixes code from {len(seen)} commits ({', '.join(map(_short, seen))}); "
        "rerun it into a fresh --out folder for results from one version of the code."
    )
