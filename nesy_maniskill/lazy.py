"""Package attributes imported on first access (PEP 562 module ``__getattr__``).

``tasks``, ``perception`` and ``skills`` re-export names whose modules import ManiSkill or
torch; importing them eagerly would make every light submodule (and every ``--help``) pay
seconds for them. Each package maps its public names to the submodule defining them and
takes its ``__getattr__`` from here, so the idiom is written once.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_getattr(package: str, homes: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package`` that imports ``package.<homes[name]>`` on the
    first access of ``name``."""

    def __getattr__(name: str) -> Any:
        if name in homes:
            return getattr(importlib.import_module(f"{package}.{homes[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
