"""Motion-planned skills (pick, place, push, look closer) acting on estimated object poses.

The names below are imported on first access (as in :mod:`nesy_maniskill.tasks`): the
skills drive ManiSkill, so importing a light submodule such as :mod:`.config` or
:mod:`.oracle` (``nesy-maniskill bench skills --help``) does not pay for ManiSkill.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "Held": "arm",
    "Failure": "config",
    "SkillConfig": "config",
    "SkillLibrary": "library",
    "SkillResult": "result",
    "ROBOTS": "robots",
    "HandGeometry": "robots",
    "RobotConfig": "robots",
    "robot_config": "robots",
}
"""Public name -> the submodule that defines it."""

__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
