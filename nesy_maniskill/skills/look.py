"""The look_closer skill: bring the wrist camera where it sees the whole object and render it there.

The view goes back as the :class:`~nesy_maniskill.skills.result.SkillResult`'s
``capture`` (for perception), never into the outcome the policy sees.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import sapien

from nesy_maniskill.skills.arm import Arm, Run
from nesy_maniskill.skills.config import Failure
from nesy_maniskill.skills.geometry import (
    Box,
    closing_angle,
    half_view_angle,
    look_at_pose,
    viewpoints,
)
from nesy_maniskill.skills.motion import PlanResult
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle
from nesy_maniskill.tasks.capture import WRIST_CAMERA, CameraCapture


def look_closer(
    arm: Arm, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None = None
) -> SkillResult:
    """Bring the wrist camera where it sees the whole object and render it there.

    The result's ``capture`` is the wrist camera's view (its ``cam2world`` the viewpoint
    used). The viewpoints are :func:`view_poses`' for the estimated box grown by
    ``view_margin_stds`` of its position std, tried in order until one can be planned.
    """
    run = arm.start(SymbolicAction(ActionKind.LOOK_CLOSER, (obj,)))
    box = Box.from_estimate(estimate)
    margin = view_margin(estimate, arm.config.view_margin_stds)
    if arm.beyond_reach(box.center):
        return SkillResult(arm.done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"]))
    others = arm.boxes({n: e for n, e in (obstacles or {}).items() if n != obj})
    arm.planner.set_obstacles({**others, obj: box})
    capture, attempts = capture_view(arm, run, obj, box, others, margin)
    if capture is None:
        blocked = bool(attempts) and attempts[-1].ok
        return SkillResult(arm.done(run, Failure.COLLISION) if blocked else arm.plan_failed(run, attempts))
    arm.park(run)
    return SkillResult(arm.done(run), capture=capture)


def capture_view(
    arm: Arm, run: Run, obj: str, box: Box, others: Mapping[str, Box], margin: float
) -> tuple[CameraCapture | None, list[PlanResult]]:
    """Move the wrist camera to the first viewpoint of :func:`view_poses` that plans (among
    ``others``, the planner's obstacles already set) and render it there.

    Returns the view and the planning attempts; no view where none planned, or where the
    arm was stopped on the way (then the last attempt planned, and ``run.info['blocked']``
    says where). ``run.info['view_methods']`` are the motions taken.
    """
    hang = arm.held.hang if arm.check_held() else arm.robot.hand.tip_below_tcp
    carry_z = arm.carry_z({**others, obj: box}, hang)
    q0 = arm.driver.arm_qpos()
    attempts: list[PlanResult] = []
    for pose in view_poses(arm, box, margin):
        segs, res = arm.transit(q0, pose, carry_z)
        attempts.append(res)
        if res.ok:
            break
    else:
        return None, attempts
    run.info["view_methods"] = [s.method for s in segs]
    if not arm.execute(segs, run):
        return None, attempts
    return arm.driver.env.capture((WRIST_CAMERA,))[WRIST_CAMERA], attempts


def view_poses(arm: Arm, box: Box, margin: float = 0.0) -> list[sapien.Pose]:
    """TCP poses that put the wrist camera where it sees the whole of ``box`` grown by
    ``margin`` (:func:`~nesy_maniskill.skills.geometry.viewpoints`: oblique from the
    robot's side first, straight down last), at the distance the camera's own field of
    view asks for; of eight camera rolls each, the two nearest the current wrist turn."""
    cfg = arm.config
    cam_to_tcp = arm.driver.tcp_to_camera(WRIST_CAMERA).inv()
    current = closing_angle(arm.driver.tcp_pose())
    toward_robot = np.asarray(arm.planner.base_pose.p[:2]) - box.xy
    half_angle = half_view_angle(*arm.driver.camera_intrinsics(WRIST_CAMERA))
    looks = viewpoints(box, toward_robot, half_angle, cfg.view_height, cfg.view_tilts, margin, cfg.view_fill)
    poses = []
    for look in looks:
        rolls = []
        for roll in np.linspace(-np.pi, np.pi, 8, endpoint=False):
            cam = look_at_pose(look.eye, look.target, [np.cos(roll), np.sin(roll), 0.0])
            rolls.append(cam * cam_to_tcp)
        rolls.sort(key=lambda p: abs(wrap_angle(closing_angle(p) - current)))
        poses += rolls[:2]
    return poses


def view_margin(estimate: ObjectEstimate, stds: float) -> float:
    """How far to grow the looked-at box so that the object is in view wherever its
    estimate allows: ``stds`` of its largest position std (0 where it states none)."""
    std = estimate.position_std
    return 0.0 if std is None else stds * max(std)
