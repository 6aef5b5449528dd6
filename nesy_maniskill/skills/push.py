"""The push skill: slide an object along the table with the closed fingers.

``push_obstacle(o, x)`` uses it to move ``o`` sideways off the scene camera's line of
sight to ``x`` (:func:`push_obstacle`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import sapien

from nesy_maniskill.skills.arm import Arm
from nesy_maniskill.skills.config import Failure, SkillConfig
from nesy_maniskill.skills.geometry import (
    Box,
    closing_angle,
    push_aside,
    push_path,
    top_down_quat,
    unit2,
)
from nesy_maniskill.skills.motion import PlanResult, Trajectory
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate
from nesy_maniskill.tasks.capture import SCENE_CAMERA


def push(
    arm: Arm,
    obj: str,
    estimate: ObjectEstimate,
    direction: Sequence[float],
    distance: float,
    obstacles: Mapping[str, ObjectEstimate] | None = None,
    hidden: str = TABLE,
) -> SkillResult:
    """Push the object ``distance`` along a horizontal ``direction`` with the closed fingers.

    The outcome's action is ``push_obstacle(obj, hidden)``: the object the push is meant
    to uncover (the table when the push is for its own sake). A push that succeeds
    reports where it aimed to leave the object (:func:`pushed_estimate`).
    """
    outcome, resting = _push(arm, obj, estimate, direction, distance, obstacles, hidden)
    return SkillResult.moving(outcome, obj, resting)


def _push(
    arm: Arm, obj: str, estimate: ObjectEstimate, direction: Sequence[float], distance: float,
    obstacles: Mapping[str, ObjectEstimate] | None, hidden: str,
) -> tuple[ActionOutcome, ObjectEstimate | None]:
    """:func:`push`'s outcome and, where it succeeded, the pushed object's resting estimate."""
    run = arm.start(SymbolicAction(ActionKind.PUSH_OBSTACLE, (obj, hidden)))
    cfg, planner, driver = arm.config, arm.planner, arm.driver
    box, others, refused = arm.approach_checks(run, obj, estimate, obstacles)
    if refused is not None:
        return refused, None
    d = unit2(direction)
    end_box = box.moved([box.center[0] + d[0] * distance, box.center[1] + d[1] * distance, box.center[2]])
    attempts: list[PlanResult] = []
    plan = _plan_stroke(arm, obj, box, others, d, distance, attempts)
    if plan is None:
        return arm.plan_failed(run, attempts), None
    segs, stroke, end = plan
    run.info["methods"] = [s.method for s in segs]
    driver.set_gripper(arm.robot.gripper_closed, cfg.close_steps)
    if not arm.execute(segs, run):
        driver.set_gripper(arm.robot.gripper_open, cfg.open_steps)
        return arm.done(run, Failure.COLLISION), None
    pushed = arm.execute([stroke], run)
    planner.set_obstacles({**others, obj: end_box})
    with planner.ignoring([obj]):
        arm.retreat(end, run)
    driver.set_gripper(arm.robot.gripper_open, cfg.open_steps)
    arm.park(run)
    if not pushed:
        return arm.done(run, Failure.COLLISION), None
    return arm.done(run), pushed_estimate(cfg, estimate, end_box)


def pushed_estimate(config: SkillConfig, estimate: ObjectEstimate, end: Box) -> ObjectEstimate:
    """Where a push leaves the object, as the skill knows it (never read from the
    simulator): its box slid to the stroke's commanded end, with the push's measured
    execution error (:attr:`~nesy_maniskill.skills.config.SkillConfig.push_std`) added to
    the estimate's own covariance where it states one (a push moves the error along with
    the object). The visibility is 0: no camera has seen it there yet.
    """
    cov = np.diag(np.square(np.asarray(config.push_std, dtype=np.float64)))
    if estimate.covariance is not None:
        cov += np.asarray(estimate.covariance)
    return ObjectEstimate(estimate.name, end.center, estimate.size, end.yaw, visibility=0.0, covariance=cov)


def _plan_stroke(
    arm: Arm, obj: str, box: Box, others: Mapping[str, Box], d: np.ndarray, distance: float,
    attempts: list[PlanResult],
) -> tuple[list[Trajectory], Trajectory, sapien.Pose] | None:
    """The first closing angle whose approach, descent behind the object and push stroke
    all plan: the motions up to the stroke's start, the stroke, and its end pose."""
    cfg, hand, planner = arm.config, arm.robot.hand, arm.planner
    path = push_path(box, d, distance, hand.finger_half_thickness, hand.tip_below_tcp, closing_angle(arm.driver.tcp_pose()))
    approach_z = arm.carry_z({**others, obj: box}, hand.tip_below_tcp)
    q0 = arm.driver.arm_qpos()
    for angle in path.closing_angles:
        quat = top_down_quat(angle)
        start = sapien.Pose([path.start[0], path.start[1], path.tcp_z], quat)
        end = sapien.Pose([path.end[0], path.end[1], path.tcp_z], quat)
        pre_z = max(box.top + hand.tip_below_tcp + cfg.approach / 2, path.tcp_z + cfg.approach)
        segs, res = arm.transit(q0, sapien.Pose([path.start[0], path.start[1], pre_z], quat), approach_z)
        attempts.append(res)
        if not res.ok:
            continue
        with planner.tight(cfg.contact_margin):
            down = planner.cartesian(segs[-1].final, start)
            with planner.ignoring([obj]):
                stroke = None if down is None else planner.cartesian(down.final, end)
        if stroke is None:
            attempts.append(PlanResult(None, Failure.PLANNING_TIMEOUT.value, f"descent or push stroke: {planner.last_line_failure}",
                                       frozenset(planner.last_blockers)))
            continue
        return [*segs, down], stroke, end
    return None


def push_obstacle(arm: Arm, obstacle: str, hidden: str, estimates: Mapping[str, ObjectEstimate]) -> SkillResult:
    """``push_obstacle(obstacle, hidden)``: push ``obstacle`` sideways off the scene
    camera's line of sight to ``hidden``, as far as :func:`push_aside` says."""
    direction, distance = push_aside(
        scene_camera_xy(arm), Box.from_estimate(estimates[hidden]),
        Box.from_estimate(estimates[obstacle]), arm.config.table_region,
    )
    return push(arm, obstacle, estimates[obstacle], direction, distance, estimates, hidden=hidden)


def scene_camera_xy(arm: Arm) -> np.ndarray:
    """Where the scene camera stands over the table (x, y): the line of sight starts there."""
    return np.asarray(arm.driver.camera_pose(SCENE_CAMERA).p[:2], dtype=np.float64)
