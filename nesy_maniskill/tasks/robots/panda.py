"""ManiSkill's Panda arms with the facts the stacking scenes and the skills need.

The subclasses add, and change nothing else: the ``observe`` keyframe (base pose and
joint positions the episodes start from), the SRDF path mplib plans with, and the joint
speed and acceleration limits of the skills' motion plans. They are registered under
ManiSkill's own uids (``panda``, ``panda_wristcam``) with ``override=True`` so that
``robot_uids="panda"`` keeps meaning what it means everywhere else; ManiSkill's
``rest`` keyframe is kept, so ManiSkill's own tasks run with these classes unchanged.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager

import numpy as np
from mani_skill import logger as maniskill_logger
from mani_skill.agents.base_agent import Keyframe
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda as ManiSkillPanda
from mani_skill.agents.robots.panda.panda_wristcam import PandaWristCam as ManiSkillPandaWristCam

from nesy_maniskill.tasks.robots.stand import OBSERVE_KEYFRAME, ROBOT_BASE_POSE

OBSERVE_QPOS = np.array([0.0, -0.6, 0.0, -2.6, 0.0, 2.0, 0.785, 0.04, 0.04])
"""Panda's ``observe`` keyframe: arm tucked back, hand down and open."""


class _StackingPanda:
    """What both Panda variants add (a mixin placed before ManiSkill's class)."""

    keyframes = dict(ManiSkillPanda.keyframes, **{OBSERVE_KEYFRAME: Keyframe(qpos=OBSERVE_QPOS, pose=ROBOT_BASE_POSE)})
    planning_joint_vel_limit = 1.2
    """rad/s for the skills' plans: ManiSkill's own solutions use 0.9; Panda's soft PD
    (stiffness 1e3) lags beyond ~1.2."""
    planning_joint_acc_limit = 1.5
    """rad/s^2 for the skills' plans."""


@contextmanager
def _quiet_override():
    """ManiSkill logs a warning for every ``override=True`` registration; ours is on purpose
    and happens in every process that makes an env, so it would sit above every one-line
    error of the command line. Other ManiSkill warnings stay visible."""
    log = maniskill_logger
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


class Panda(_StackingPanda, ManiSkillPanda):
    """ManiSkill's ``panda`` (panda_v2, no camera: the stacking env mounts the wrist camera)."""

    srdf_path = ManiSkillPanda.urdf_path.replace(".urdf", ".srdf")


class PandaWristCam(_StackingPanda, ManiSkillPandaWristCam):
    """ManiSkill's ``panda_wristcam`` (panda_v3 with its RealSense on the hand)."""

    srdf_path = ManiSkillPandaWristCam.urdf_path.replace(".urdf", ".srdf")


with _quiet_override():
    register_agent(override=True)(Panda)
    register_agent(override=True)(PandaWristCam)
