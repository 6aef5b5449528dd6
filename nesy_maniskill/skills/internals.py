"""The one place where the skills reach past ManiSkill's public API (ManiSkill 3.0.x).

The driver (:mod:`nesy_maniskill.skills.driver`) steps the scene itself instead of
calling ``env.step``, which evaluates the task and builds observations after every
control step (about ten times the physics, see the driver's docstring). Two things that
needs have no public API, and this module is all that touches them, so that a ManiSkill
upgrade that renames them is fixed here:

* ``Joint._objs[0]``: the PhysX joint (``sapien.physx.PhysxArticulationJoint``) behind a
  ManiSkill joint struct of a single-scene env. Its ``set_drive_target`` takes a plain
  float; the struct's public setter converts every call through torch tensors, which at
  hundreds of calls per control step costs more than the physics.
* ``BaseEnv._elapsed_steps``: the env's step counter. ``elapsed_steps`` is a read-only
  property, yet a step taken by the skills must count in it just as one taken by
  ``env.step`` does (whoever reads ``elapsed_steps`` sees every control step).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def physx_joints(joints: Sequence[Any]) -> list[Any]:
    """The PhysX joints behind ManiSkill joint structs of a single-scene env (``_objs[0]``)."""
    return [joint._objs[0] for joint in joints]


def count_control_step(env: Any) -> None:
    """Count one control step in the unwrapped env's ``elapsed_steps`` (``_elapsed_steps``)."""
    env._elapsed_steps += 1
