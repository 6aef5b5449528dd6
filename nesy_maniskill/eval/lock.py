"""One ``eval`` at a time per run folder: a lock file holding the holder's pid.

Two processes writing the same run folder would both run every missing episode (each
reads the store before the other has written to it). So ``eval`` holds
``<run folder>/eval.lock`` while it runs; a second ``eval`` on the same folder refuses
with the holder's pid. A lock whose pid is no longer alive (a killed run, a crashed
machine) is stale and taken over. The lock is a hard link to a file already holding the
pid, made with ``os.link`` (which fails if the name exists), so of two processes
starting together exactly one wins, and a lock file is never seen without its pid.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from nesy_maniskill.errors import UserError

LOCK_NAME = "eval.lock"


class RunFolderLocked(UserError):
    """The run folder is held by another live ``eval`` process."""


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists (signal 0 checks without signalling)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        return True
    return True


def holder(path: Path) -> int | None:
    """The pid written in a lock file, or ``None`` if it is unreadable or empty."""
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


@contextmanager
def run_lock(folder: str | Path) -> Iterator[Path]:
    """Hold ``folder``'s lock for the ``with`` block (the folder is created if missing)."""
    folder = Path(folder)
    path = folder / LOCK_NAME
    mine = folder / f".{LOCK_NAME}.{os.getpid()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        mine.write_text(f"{os.getpid()}\n")
    except OSError as e:  # below a regular file, read-only, /proc: a user's choice of --out
        raise UserError(f"cannot make run folder {folder} ({e.strerror or e}); "
                        "choose another --out") from None
    try:
        _take(path, mine, folder)
    finally:
        mine.unlink(missing_ok=True)
    try:
        yield path
    finally:
        if holder(path) == os.getpid():
            path.unlink(missing_ok=True)


def _take(path: Path, mine: Path, folder: Path) -> None:
    for _ in range(2):  # a second try after removing a stale lock
        try:
            os.link(mine, path)
        except FileExistsError:
            pid = holder(path)
            if pid is not None and pid_alive(pid):
                raise RunFolderLocked(
                    f"run folder {folder} is in use by another eval (pid {pid}, lock file {path}); "
                    "wait for it to finish or choose another --out"
                ) from None
            path.unlink(missing_ok=True)  # stale: its holder is gone
            continue
        return
    raise RunFolderLocked(f"could not take the lock {path}: another eval keeps replacing it")
