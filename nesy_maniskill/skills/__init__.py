"""Motion-planned skills (pick, place, push, look closer) acting on estimated object poses."""

from nesy_maniskill.skills.library import Failure, Held, SkillConfig, SkillLibrary
from nesy_maniskill.skills.robots import ROBOTS, HandGeometry, RobotConfig, robot_config

__all__ = [
    "ROBOTS",
    "Failure",
    "HandGeometry",
    "Held",
    "RobotConfig",
    "SkillConfig",
    "SkillLibrary",
    "robot_config",
]
