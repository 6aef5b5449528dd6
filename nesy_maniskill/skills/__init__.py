"""Motion-planned skills (pick, place, push, look closer) acting on estimated object poses.

The names below are imported on first access (as in :mod:`nesy_maniskill.tasks`): the
skills drive ManiSkill, so importing a light submodule such as :mod:`.config` or
:mod:`.oracle` (``nesy-maniskill bench skills --help``) does not pay for ManiSkill.
"""

from __future__ import annotations

from nesy_maniskill.lazy import lazy_getattr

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


__getattr__ = lazy_getattr(__name__, _HOMES)
