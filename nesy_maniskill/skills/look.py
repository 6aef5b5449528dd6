"""The look_closer skill: bring the wrist camera close above an object and render it there.

The view goes back as the :class:`~nesy_maniskill.skills.result.SkillResult`'s
``capture`` (for perception), never into the outcome the policy sees.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import sapien

from nesy_maniskill.skills.arm import Arm
from nesy_maniskill.skills.config import Failure
from nesy_maniskill.skills.geometry import Box, closing_angle, look_at_pose, unit2
from nesy_maniskill.skills.motion import PlanResult
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle
from nesy_maniskill.tasks.capture import WRIST_CAMERA


def look_closer(
    arm: Arm, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None = None
) -> SkillResult:
    """Bring the wrist camera close above the object and render it there.

    The result's ``capture`` is the wrist camera's view (its ``cam2world`` the viewpoint
    used). A straight-down view from ``view_height`` above the estimated top is tried
    first, then higher and tilted ones.
    """
    run = arm.start(SymbolicAction(ActionKind.LOOK_CLOSER, (obj,)))
    box = Box.from_estimate(estimate)
    if arm.beyond_reach(box.center):
        return SkillResult(arm.done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"]))
    others = arm.boxes({n: e for n, e in (obstacles or {}).items() if n != obj})
    arm.planner.set_obstacles({**others, obj: box})
    hang = arm.held.hang if arm.check_held() else arm.robot.hand.tip_below_tcp
    carry_z = arm.carry_z({**others, obj: box}, hang)
    q0 = arm.driver.arm_qpos()
    attempts: list[PlanResult] = []
    for pose in view_poses(arm, box):
        segs, res = arm.transit(q0, pose, carry_z)
        attempts.append(res)
        if res.ok:
            break
    else:
        return SkillResult(arm.plan_failed(run, attempts))
    run.info["methods"] = [s.method for s in segs]
    if not arm.execute(segs, run):
        return SkillResult(arm.done(run, Failure.COLLISION))
    capture = arm.driver.env.capture((WRIST_CAMERA,))[WRIST_CAMERA]
    arm.park(run)
    return SkillResult(arm.done(run), capture=capture)


def view_poses(arm: Arm, box: Box) -> list[sapien.Pose]:
    """TCP poses that put the wrist camera over the object, looking at its top centre:
    straight down, higher straight down, then tilted towards the robot; of eight camera
    rolls each, the two nearest the current wrist turn."""
    cfg = arm.config
    target = np.array([box.center[0], box.center[1], box.top])
    cam_to_tcp = arm.driver.tcp_to_camera(WRIST_CAMERA).inv()
    current = closing_angle(arm.driver.tcp_pose())
    toward_robot = unit2(np.asarray(arm.planner.base_pose.p[:2]) - target[:2])
    poses = []
    for tilt, height in ((0.0, cfg.view_height), (0.0, cfg.view_height + 0.08), (cfg.view_tilt, cfg.view_height)):
        offset = np.array([toward_robot[0] * np.sin(tilt), toward_robot[1] * np.sin(tilt), np.cos(tilt)])
        eye = target + height * offset
        rolls = []
        for roll in np.linspace(-np.pi, np.pi, 8, endpoint=False):
            cam = look_at_pose(eye, target, [np.cos(roll), np.sin(roll), 0.0])
            rolls.append(cam * cam_to_tcp)
        rolls.sort(key=lambda p: abs(wrap_angle(closing_angle(p) - current)))
        poses += rolls[:2]
    return poses
