"""The one place where the package reaches past ManiSkill's public API (ManiSkill 3.0.x).

It lives in ``tasks`` (the lowest package that drives ManiSkill) so that the tasks and the
skills above them share it, and a ManiSkill upgrade that renames these is fixed here. The
driver (:mod:`nesy_maniskill.skills.driver`) steps the scene itself instead of calling
``env.step``, which evaluates the task and builds observations after every control step
(about ten times the physics, see the driver's docstring); the robot's collision surface
(:mod:`nesy_maniskill.tasks.robots.body`) samples each link's collision shapes. Three things
those need have no public API:

* ``Joint._objs[0]``: the PhysX joint (``sapien.physx.PhysxArticulationJoint``) behind a
  ManiSkill joint struct of a single-scene env. Its ``set_drive_target`` takes a plain
  float; the struct's public setter converts every call through torch tensors, which at
  hundreds of calls per control step costs more than the physics.
* ``BaseEnv._elapsed_steps``: the env's step counter. ``elapsed_steps`` is a read-only
  property, yet a step taken by the skills must count in it just as one taken by
  ``env.step`` does (whoever reads ``elapsed_steps`` sees every control step).
* ``Link._bodies``: the PhysX link components behind a ManiSkill link struct, whose
  collision shapes the struct does not expose (it offers only render-shape meshes and the
  whole articulation's merged collision mesh, neither of which is per link).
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


def link_collision_shapes(link: Any) -> list[Any]:
    """The PhysX collision shapes of a ManiSkill link struct (``_bodies``), in body order."""
    return [shape for body in link._bodies for shape in body.get_collision_shapes()]
