"""The three registered stacking tasks: Simple Stack, Deep Stack, Clear+Stack."""

from __future__ import annotations

from mani_skill.utils.registration import register_env

import nesy_maniskill.tasks.robots  # noqa: F401  (registers the ur5 agent)
from nesy_maniskill.registration import MAX_EPISODE_STEPS, TASKS, env_id, unregister_lazy
from nesy_maniskill.tasks.base import NeSyStackEnv

unregister_lazy()  # ManiSkill's register_env below writes the real gymnasium specs


@register_env(TASKS["simple_stack"], max_episode_steps=MAX_EPISODE_STEPS)
class SimpleStackEnv(NeSyStackEnv):
    """
    **Task Description:**
    Build a tower of three: the goal is ``On(A, B)`` and ``On(B, C)`` over three of the
    scene's YCB objects (or their primitive stand-ins), among distractors.

    **Randomizations:**
    - 3-6 objects (``num_objects``: an int or a (low, high) range within 3-10), drawn
      without replacement from 11 stackable YCB models
    - tower bases get random xy positions in the workspace and random yaw, without overlap
    - with ``prestack_prob``, up to two pickable objects start on top of others
    - which objects play A, B, C, subject to feasibility: A and B can be picked, each
      support is larger than what goes on it, and the goal does not hold at reset
    - robot joint positions get Gaussian noise (``robot_init_qpos_noise``)
    - ``sensor``: what the cameras deliver (``capture()``), seeded by the episode seed and the
      number of views taken: ``"ideal"`` (the render, default), ``"noisy"`` (Kinect-style depth
      noise, holes and quantisation, colour noise and exposure; see
      ``nesy_maniskill.tasks.sensors.depth_noise``) or ``"stereo"`` (active stereo: two IR views
      of a dot-pattern projector matched by OpenCV SGBM, ``...sensors.stereo``); scene and
      wrist cameras alike
    - ``domain_randomization=True``: per-episode ambient and directional light intensities, key
      light direction, and scene-camera pose jitter (about 2 cm, 2 degrees) on a camera mount;
      the captured calibration is the true, jittered one

    **Success Conditions:**
    - every goal atom holds in the simulator's state (see ``nesy_maniskill.symbolic.predicates``)
    - the objects named in the goal are static
    - the robot holds nothing
    """

    TASK_NAME = "simple_stack"
    DEFAULT_GOAL = "On(A,B), On(B,C)"
    DEFAULT_NUM_OBJECTS = (3, 6)


@register_env(TASKS["deep_stack"], max_episode_steps=MAX_EPISODE_STEPS)
class DeepStackEnv(NeSyStackEnv):
    """
    **Task Description:**
    Three On relations at once: ``On(A, B)``, ``On(C, D)`` and ``On(D, E)`` (a pair and a
    tower of three) over five of the scene's objects, among distractors.

    **Randomizations:**
    - 5-8 objects (``num_objects`` within 3-10, at least 5), from 11 stackable YCB models
    - random non-overlapping layout and yaw; up to two pickable objects start stacked
    - the binding of A-E to objects is feasible (A, C, D pickable; larger below smaller)
      and the goal does not hold at reset
    - robot joint noise
    - ``sensor`` (``"ideal"`` | ``"noisy"`` | ``"stereo"``) and ``domain_randomization``, as in
      Simple Stack

    **Success Conditions:**
    - all three On atoms hold in the simulator's state
    - the five goal objects are static
    - the robot holds nothing
    """

    TASK_NAME = "deep_stack"
    DEFAULT_GOAL = "On(A,B), On(C,D), On(D,E)"
    DEFAULT_NUM_OBJECTS = (5, 8)


@register_env(TASKS["clear_stack"], max_episode_steps=MAX_EPISODE_STEPS)
class ClearStackEnv(NeSyStackEnv):
    """
    **Task Description:**
    Clear one object and stack two others: the goal is ``Clear(A)`` and ``On(B, C)``,
    where A starts with a pickable object on top of it that must be moved away.

    **Randomizations:**
    - 4-7 objects (``num_objects`` within 3-10), from 11 stackable YCB models
    - A is always covered at reset; up to two further distractor stacks
    - random non-overlapping layout and yaw; feasible binding of A, B, C
    - robot joint noise
    - ``sensor`` (``"ideal"`` | ``"noisy"`` | ``"stereo"``) and ``domain_randomization``, as in
      Simple Stack

    **Success Conditions:**
    - nothing is On A and On(B, C) holds in the simulator's state
    - A, B and C are static
    - the robot holds nothing
    """

    TASK_NAME = "clear_stack"
    DEFAULT_GOAL = "Clear(A), On(B,C)"
    DEFAULT_NUM_OBJECTS = (4, 7)


__all__ = ["MAX_EPISODE_STEPS", "TASKS", "ClearStackEnv", "DeepStackEnv", "SimpleStackEnv", "env_id"]
