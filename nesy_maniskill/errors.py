"""The one exception family for mistakes a user can fix (a bad option, file or setting).

Commands raise a :class:`UserError` (or a subclass: ``ProtocolError``,
``CheckpointError``, ...) with a message that names the problem and the valid choices;
``nesy-maniskill``'s ``main`` catches the family once and prints ``error: <message>`` as
one line on stderr with exit status 2 (argparse's status for bad arguments; 130 for
:class:`RunInterrupted`), instead of a traceback. Anything else is a bug and keeps its
traceback. This module imports nothing, so every part of the package can raise these errors.
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input, reported as one line and :attr:`exit_status` (2) by the command line."""

    exit_status: int = 2


class RunInterrupted(UserError):
    """A run stopped by Ctrl-C; the message says what is stored and how to resume (one
    line, like every other answer of the command line, but exit status 130, 128 + SIGINT,
    as shells and schedulers expect of an interrupted command)."""

    exit_status: int = 130
