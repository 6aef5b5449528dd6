"""ManiSkill environments, robots and object sets.

``TASKS`` and ``env_id`` come from :mod:`nesy_maniskill.registration` (no ManiSkill
import); the env classes are imported on first access, which registers the tasks and the
``ur5`` agent with ManiSkill. Submodules such as :mod:`.scenes` or :mod:`.demo` can thus be
imported (e.g. for ``--help``) without paying for ManiSkill.
"""

from __future__ import annotations

import importlib
from typing import Any

from nesy_maniskill.registration import TASKS, env_id

_ENV_CLASSES = ("ClearStackEnv", "DeepStackEnv", "SimpleStackEnv")

__all__ = ["TASKS", *_ENV_CLASSES, "env_id"]


def __getattr__(name: str) -> Any:
    if name in _ENV_CLASSES:
        return getattr(importlib.import_module("nesy_maniskill.tasks.stacking"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
