"""The pick skill: a top-down grasp across the estimate's shortest side, then a lift.

Look, then grasp: where the grasp's odds (:func:`~nesy_maniskill.planning.tolerance.grasp_odds`,
from the opening, the object's width across the fingers and the estimate's covariance)
are below ``SkillConfig.refine_below`` (``refine="auto"``; ``"always"`` looks before
every pick), a pick given a :data:`Refiner` first brings the wrist camera to a viewpoint
of the object (:func:`~nesy_maniskill.skills.look.capture_view`), refines the estimate
from that view and plans its grasp on the refined one from there: still one pick, its
``info["refine"]`` keeping the view's pose and the estimates and odds before and after.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import sapien

from nesy_maniskill.planning.tolerance import grasp_odds, half_width_across, in_hand_variance
from nesy_maniskill.skills.arm import Arm, Held, Run
from nesy_maniskill.skills.config import Failure
from nesy_maniskill.skills.geometry import (
    Box,
    closing_angle,
    grasp_angles,
    grasp_tcp_height,
    tilted_quat,
)
from nesy_maniskill.skills.look import capture_view, view_margin
from nesy_maniskill.skills.motion import PlanResult, Trajectory
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle
from nesy_maniskill.tasks.capture import CameraCapture

Refiner = Callable[[CameraCapture], Mapping[str, ObjectEstimate]]
"""How a pick refines its estimate from a wrist view: the view -> every object's estimate
once the view is fused into the belief (the runner's is its perceiver's ``look_closer``).
Perception stays outside the skills, which are tested without it."""


def pick(
    arm: Arm, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None = None,
    refiner: Refiner | None = None,
) -> SkillResult:
    """Top-down grasp across the estimate's shortest side, then lift clear of everything.

    ``obstacles`` are the other objects' estimates (collision boxes). The grasp closes
    ``grasp_depth`` below the top of tall objects and at mid-height of flat ones. When no
    grasp can be planned because the hand would hit neighbours, ``info["blocked_by"]``
    names them (:meth:`Arm.plan_failed`; a caller may push the object away from them and
    try again). Once the arm
    has moved, the object is reported moved to no stated place: lifted into the hand, or
    perhaps nudged by a grasp that missed. ``info["grasp_p"]`` is the grasp's odds on the
    given estimate (``None`` where it states no covariance); with a ``refiner``, a pick
    whose odds are low looks first (see the module doc).

    The grasp is felt after closing and after lifting: both fingers press on the object
    and their width reads about its estimated width across them
    (``info["finger_width"]``, within ``SkillConfig.feel_tol``). A grasp that missed
    opens, rises back and, given a ``refiner`` (perception is there to use it), looks at
    the object where it now lies: the result's ``capture`` is that wrist view, so the
    next belief has a fresh estimate of the object the fingers may have nudged.
    """
    views: list[CameraCapture] = []
    outcome = _pick(arm, obj, estimate, obstacles, refiner, views)
    return replace(SkillResult.moving(outcome, obj), capture=views[0] if views else None)


def grasp_angle(arm: Arm, estimate: ObjectEstimate) -> float | None:
    """The closing angle of the first grasp :func:`pick` would try on ``estimate`` (``None``
    where no side fits the hand)."""
    angles = _angles(arm, Box.from_estimate(estimate))
    return angles[0] if angles else None


def grasp_probability(arm: Arm, estimate: ObjectEstimate) -> float | None:
    """The odds of the first grasp :func:`pick` would try on ``estimate`` (0 where no side
    fits the hand; ``None`` where the estimate states no covariance)."""
    angle = grasp_angle(arm, estimate)
    return 0.0 if angle is None else _odds(arm, estimate, angle)


def _angles(arm: Arm, box: Box) -> list[float]:
    return grasp_angles(box, closing_angle(arm.driver.tcp_pose()), arm.robot.hand.max_opening - arm.config.width_margin)


def _odds(arm: Arm, estimate: ObjectEstimate, angle: float) -> float | None:
    """The odds of the straight-down grasp at full depth closing along ``angle``."""
    hand = arm.robot.hand
    tcp_z = grasp_tcp_height(Box.from_estimate(estimate), hand.tip_below_tcp, arm.config.grasp_depth)
    odds = grasp_odds(estimate, angle, tcp_z, hand.gripper)
    return None if odds is None else odds.probability


def _pick(
    arm: Arm, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None,
    refiner: Refiner | None, views: list[CameraCapture],
) -> ActionOutcome:
    """:func:`pick`'s outcome; the wrist view taken after a missed grasp is appended to ``views``."""
    run = arm.start(SymbolicAction(ActionKind.PICK, (obj,)))
    cfg, robot, driver = arm.config, arm.robot, arm.driver
    box, others, refused = arm.approach_checks(run, obj, estimate, obstacles)
    if refused is not None:
        return refused
    angles = _angles(arm, box)
    if not angles:
        return arm.done(run, Failure.TOO_WIDE, size=box.size)
    odds = run.info["grasp_p"] = _odds(arm, estimate, angles[0])
    low = odds is not None and odds < cfg.refine_below
    if refiner is not None and (cfg.refine == "always" or (cfg.refine == "auto" and low)):
        looked = _look_first(arm, run, obj, estimate, box, others, refiner)
        if isinstance(looked, ActionOutcome):
            return looked
        if looked is not estimate:
            estimate, box = looked, Box.from_estimate(looked)
            arm.planner.set_obstacles({**others, obj: box})
            angles = _angles(arm, box)
            if not angles:
                return arm.done(run, Failure.TOO_WIDE, size=box.size)
            run.info["refine"]["p_after"] = _odds(arm, estimate, angles[0])
    attempts: list[PlanResult] = []
    plan = _plan_grasp(arm, run, obj, box, others, angles, attempts)
    if plan is None:
        return arm.plan_failed(run, attempts)
    segs, down, lift, unrolled, angle, hang = plan
    run.info["methods"] = [s.method for s in segs]
    if not arm.execute([*segs, down], run):
        return arm.done(run, Failure.COLLISION)
    driver.set_gripper(robot.gripper_closed, cfg.close_steps)
    across = 2.0 * float(half_width_across(np.asarray(box.size[:2]) / 2, box.yaw - angle, robot.hand.finger_half_thickness))
    if not _feels(arm, run, obj, across, "closed"):
        driver.set_gripper(robot.gripper_open, cfg.open_steps)
        arm.execute([Trajectory(down.positions[::-1], "cartesian")], run)
        if refiner is not None:  # the miss says the estimate is off by more than it states: look wider
            margin = view_margin(estimate, cfg.view_margin_stds) + robot.hand.max_opening / 2
            view, _ = capture_view(arm, run, obj, box, others, margin)
            run.info["missed_view"] = None if view is None else np.asarray(view.cam2world, dtype=np.float64).tolist()
            views += [] if view is None else [view]
        return arm.done(run, Failure.GRASP_MISSED)
    # Squeezed between the pads the object lies flat against them: it keeps the pose it
    # has relative to the hand without its roll.
    in_tcp = unrolled.inv() * sapien.Pose(list(box.center), [np.cos(box.yaw / 2), 0, 0, np.sin(box.yaw / 2)])
    held = Held(obj, box.size, in_tcp, wrap_angle(box.yaw - angle), hang, (box.center[0], box.center[1]),
                in_hand_variance(estimate, angle))
    arm.grasp(held, np.asarray(box.size) - 0.004)
    arm.execute([lift], run)  # lifting may lag under load; what matters is the grasp
    if not _feels(arm, run, obj, across, "lifted"):
        arm.let_go()
        driver.set_gripper(robot.gripper_open, cfg.open_steps)
        return arm.done(run, Failure.GRASP_SLIPPED)
    arm.park(run)
    if not arm.check_held():
        return arm.done(run, Failure.GRASP_SLIPPED)
    return arm.done(run)


def _feels(arm: Arm, run: Run, obj: str, across: float, stage: str) -> bool:
    """Whether the hand holds ``obj``: both fingers press on it (the tactile signal) and
    their width, the gripper's own reading, is within ``feel_tol`` of ``across`` (its
    estimated width between the pads), so fingers closed on a corner, or on nothing, do
    not count as a grasp. The reading is kept in ``info["finger_width"][stage]``."""
    width = float(np.sum(arm.driver.finger_qpos()))
    run.info.setdefault("finger_width", {"expected": across})[stage] = width
    return arm.driver.grasping(obj) and abs(width - across) <= arm.config.feel_tol


def _look_first(
    arm: Arm, run: Run, obj: str, estimate: ObjectEstimate, box: Box, others: Mapping[str, Box], refiner: Refiner,
) -> ObjectEstimate | ActionOutcome:
    """Look at ``obj`` with the wrist camera and refine its estimate: the refined estimate,
    ``estimate`` itself where no viewpoint planned or the view did not see the object
    (``info["refine"]["skipped"]`` says which), or the pick's outcome where the arm was
    stopped on the way."""
    record: dict[str, Any] = {"p_before": run.info["grasp_p"], "before": estimate_record(estimate)}
    run.info["refine"] = record
    capture, attempts = capture_view(arm, run, obj, box, others, view_margin(estimate, arm.config.view_margin_stds))
    if capture is None:
        if attempts and attempts[-1].ok:
            return arm.done(run, Failure.COLLISION)
        record["skipped"] = "no viewpoint planned"
        return estimate
    record["view"] = np.asarray(capture.cam2world, dtype=np.float64).tolist()
    refined = refiner(capture).get(obj)
    if refined is None:
        record["skipped"] = "the view did not see the object"
        return estimate
    record["after"] = estimate_record(refined)
    return refined


def estimate_record(estimate: ObjectEstimate) -> dict[str, Any]:
    """An estimate as plain lists, for the outcome's info (and the stored decision)."""
    cov = estimate.covariance_matrix
    return {
        "pose": [*map(float, estimate.position), float(estimate.yaw)],
        "size": [float(v) for v in estimate.size],
        "covariance": None if cov is None else cov.tolist(),
    }


def _plan_grasp(
    arm: Arm, run: Run, obj: str, box: Box, others: Mapping[str, Box], angles: Sequence[float],
    attempts: list[PlanResult],
) -> tuple[list[Trajectory], Trajectory, Trajectory, sapien.Pose, float, float] | None:
    """The first grasp option that plans: approach, descent and lift; ``None`` if none does.

    Shallower grasps come second (they keep the palm above a taller neighbour), tilted
    ones next (they reach farther than straight-down ones), rolled grasps (about the TCP
    x axis) are the last resort at the very edge of reach: the pads meet the faces at an
    angle and the object turns in the hand to lie flat against them, which the held pose
    accounts for. Returns the approach, the descent, the lift, the grasp pose without its
    roll, the closing angle and how far the object hangs below the TCP; every attempt is
    appended to ``attempts``.
    """
    cfg, hand, planner = arm.config, arm.robot.hand, arm.planner
    q0 = arm.driver.arm_qpos()
    approach_z = arm.carry_z({**others, obj: box}, hand.tip_below_tcp)
    options = [(d, 0.0, 0.0) for d in (cfg.grasp_depth, cfg.grasp_depth / 2)]
    options += [(cfg.grasp_depth, t, 0.0) for t in (cfg.reach_tilt, -cfg.reach_tilt)]
    options += [(cfg.grasp_depth, 0.0, r) for r in (cfg.reach_roll, -cfg.reach_roll)]
    for depth, tilt, roll in options:
        # a rolled hand lowers one finger tip: raise the grasp to keep it off the support
        tcp_z = grasp_tcp_height(box, hand.tip_below_tcp, depth) + np.sin(abs(roll)) * hand.max_opening / 2
        for angle in angles:
            unrolled = sapien.Pose([box.center[0], box.center[1], tcp_z], tilted_quat(angle, tilt))
            grasp = unrolled * sapien.Pose(q=[np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0])
            pre = _pregrasp(arm, box, grasp.q, tcp_z)
            segs, res = arm.transit(q0, pre, approach_z)
            attempts.append(res)
            if not res.ok:
                continue
            with planner.ignoring([obj]), planner.tight(cfg.contact_margin):
                down = planner.cartesian(segs[-1].final, grasp)
                lift = None if down is None else _lift(arm, down.final, grasp)
            if down is None or lift is None:
                attempts.append(PlanResult(None, Failure.PLANNING_TIMEOUT.value, f"descent or lift: {planner.last_line_failure}",
                                           frozenset(planner.last_blockers)))
                continue
            run.info["grasp"] = {"depth": depth, "tilt": tilt, "roll": roll, "closing_angle": angle, "tcp_z": tcp_z}
            return segs, down, lift, unrolled, angle, tcp_z - box.bottom
    return None


def _pregrasp(arm: Arm, box: Box, q: Sequence[float], tcp_z: float) -> sapien.Pose:
    """The pose above a grasp (TCP height ``tcp_z``, orientation ``q``) the hand descends from."""
    return sapien.Pose([box.center[0], box.center[1], max(box.top + arm.robot.hand.tip_below_tcp + arm.config.approach, tcp_z)], q)


def pregrasp_poses(arm: Arm, box: Box) -> list[sapien.Pose]:
    """The pre-grasp poses :func:`pick` tries first: straight down at the full grasp depth,
    one per closing angle that fits the hand (nearest the wrist's turn first)."""
    tcp_z = grasp_tcp_height(box, arm.robot.hand.tip_below_tcp, arm.config.grasp_depth)
    return [_pregrasp(arm, box, tilted_quat(angle, 0.0), tcp_z) for angle in _angles(arm, box)]


def _lift(arm: Arm, start_q: np.ndarray, pose: sapien.Pose) -> Trajectory | None:
    """Straight up by ``lift``, or by half of it where the full height is out of reach."""
    for height in (arm.config.lift, arm.config.lift / 2):
        up = arm.planner.cartesian(start_q, sapien.Pose([pose.p[0], pose.p[1], pose.p[2] + height], pose.q))
        if up is not None:
            return up
    return None
