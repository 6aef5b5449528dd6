"""Where the stacking scenes stand every robot, and the name of the keyframe they start from."""

from __future__ import annotations

import sapien

ROBOT_BASE_POSE = sapien.Pose(p=[-0.615, 0.0, 0.0])
"""Where the stacking scenes put the base: the same place as Panda on TableSceneBuilder."""

OBSERVE_KEYFRAME = "observe"
"""The keyframe every NeSy agent has: the arm tucked back towards its base, gripper down
and open, so the scene camera sees the whole workspace. Episodes start there."""
