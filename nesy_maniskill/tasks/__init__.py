"""ManiSkill environments, robots and object sets.

``TASKS`` and ``env_id`` come from :mod:`nesy_maniskill.registration` (no ManiSkill
import); the env classes are imported on first access, which registers the tasks and the
``ur5`` agent with ManiSkill. Submodules such as :mod:`.scenes` or :mod:`.demo` can thus be
imported (e.g. for ``--help``) without paying for ManiSkill.
"""

from __future__ import annotations

from nesy_maniskill.lazy import lazy_getattr
from nesy_maniskill.registration import TASKS, env_id

_ENV_CLASSES = ("ClearStackEnv", "DeepStackEnv", "SimpleStackEnv")

__all__ = ["TASKS", *_ENV_CLASSES, "env_id"]


__getattr__ = lazy_getattr(__name__, dict.fromkeys(_ENV_CLASSES, "stacking"))
