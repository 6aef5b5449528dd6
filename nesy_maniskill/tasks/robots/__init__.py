"""Robots of nesy-maniskill; importing this package registers them with ManiSkill.

``ur5`` is added; ``panda`` and ``panda_wristcam`` are ManiSkill's, re-registered as
subclasses that carry the stacking scenes' keyframe and the skills' planning limits.
"""

from nesy_maniskill.tasks.robots.panda import Panda, PandaWristCam
from nesy_maniskill.tasks.robots.stand import OBSERVE_KEYFRAME, ROBOT_BASE_POSE
from nesy_maniskill.tasks.robots.ur5 import UR5

__all__ = ["OBSERVE_KEYFRAME", "ROBOT_BASE_POSE", "UR5", "Panda", "PandaWristCam"]
