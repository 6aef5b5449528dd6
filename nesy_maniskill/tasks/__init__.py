"""ManiSkill environments, robots and object sets; importing this registers them."""

from nesy_maniskill.tasks.stacking import TASKS, ClearStackEnv, DeepStackEnv, SimpleStackEnv, env_id

__all__ = ["TASKS", "ClearStackEnv", "DeepStackEnv", "SimpleStackEnv", "env_id"]
