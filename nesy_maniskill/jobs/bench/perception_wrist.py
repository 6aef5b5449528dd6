"""The wrist views of ``nesy-maniskill bench perception --wrist K``: ``look_closer``'s
capture and the view from the pre-grasp pose, measured on their own.

For up to K objects of each scene the wrist camera is put where a skill would put it, at
the first of its poses inverse kinematics reaches: ``look`` where the ``look_closer``
skill looks (obliquely from the robot's side, far enough to see the whole object, straight
down only as a fallback; :func:`~nesy_maniskill.skills.look.view_poses`), ``pregrasp``
where ``pick`` starts its descent (:func:`~nesy_maniskill.skills.pick.pregrasp_poses`).
The arm's joints are set there without a simulation step, so nothing else in the scene
moves; the view is captured through the env's sensor model and the joints are set back. The viewpoint is planned on the object's
true box (no margin for uncertainty): the view the skill takes from a perfect estimate, so what is measured is the
close view's own reading, not the scene view's error carried into where to look.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch

from nesy_maniskill.skills.geometry import Box
from nesy_maniskill.skills.library import SkillLibrary
from nesy_maniskill.skills.look import view_poses
from nesy_maniskill.skills.oracle import true_estimates
from nesy_maniskill.skills.pick import pregrasp_poses
from nesy_maniskill.tasks.capture import WRIST_CAMERA, CameraCapture

Viewpoint = Literal["look", "pregrasp"]
VIEWPOINTS: tuple[Viewpoint, ...] = ("look", "pregrasp")


class WristViewer:
    """Captures of the wrist camera at ``look_closer``'s viewpoints, for one env (in the
    skills' control mode, :data:`~nesy_maniskill.skills.driver.CONTROL_MODE`)."""

    def __init__(self, env) -> None:
        self.env = env
        self.library = SkillLibrary(env)

    def capture(self, name: str, viewpoint: Viewpoint = "look") -> CameraCapture | None:
        """The wrist view of object ``name`` from ``viewpoint`` (see the module doc), None
        where no pose of it is reachable."""
        arm = self.library.arm
        robot = arm.driver.agent.robot
        box = Box.from_estimate(true_estimates(self.env)[name])
        start = robot.get_qpos().clone()
        q0 = arm.driver.arm_qpos()
        poses = view_poses(arm, box) if viewpoint == "look" else pregrasp_poses(arm, box)
        for pose in poses:
            solutions = arm.planner.ik(pose, q0)
            if solutions:
                break
        else:
            return None
        q = start.clone()
        q[0, : arm.robot.arm_dof] = torch.as_tensor(np.asarray(solutions[0]), dtype=q.dtype)
        try:
            robot.set_qpos(q)
            return self.env.unwrapped.capture((WRIST_CAMERA,))[WRIST_CAMERA]
        finally:
            robot.set_qpos(start)
