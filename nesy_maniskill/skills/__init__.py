"""Motion-planned skills (pick, place, push, look closer) acting on estimated object poses."""

from nesy_maniskill.skills.arm import Held
from nesy_maniskill.skills.config import Failure, SkillConfig
from nesy_maniskill.skills.library import SkillLibrary
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.skills.robots import ROBOTS, HandGeometry, RobotConfig, robot_config

__all__ = [
    "ROBOTS",
    "Failure",
    "HandGeometry",
    "Held",
    "RobotConfig",
    "SkillConfig",
    "SkillLibrary",
    "SkillResult",
    "robot_config",
]
