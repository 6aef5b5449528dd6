"""Robots added to ManiSkill by nesy-maniskill; importing this package registers them."""

from nesy_maniskill.tasks.robots.ur5 import UR5

__all__ = ["UR5"]
