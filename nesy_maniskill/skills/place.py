"""The place skill: put the held object down on another object or on a free table spot."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
import sapien

from nesy_maniskill.skills.arm import Arm, Held, Run
from nesy_maniskill.skills.config import Failure, SkillConfig
from nesy_maniskill.skills.geometry import (
    Box,
    closing_angle,
    free_table_spots,
    place_offsets,
    place_yaws,
)
from nesy_maniskill.skills.motion import PlanResult, Trajectory
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle

TABLE_TRIES = 4
"""How many spread-out table spots ``place(x, table)`` tries before it gives up."""
SPOT_SPREAD = 0.1  # m between tried spots: neighbouring grid cells fail for the same reason


def place(
    arm: Arm,
    obj: str,
    on: ObjectEstimate | None = None,
    at: Sequence[float] | None = None,
    obstacles: Mapping[str, ObjectEstimate] | None = None,
) -> SkillResult:
    """Put the held object down on a target object (``on``) or on the table (``at``).

    ``on``: the target's estimate; the object is lowered until its bottom is
    ``release_gap`` above the target's estimated top (position.z + size.z / 2), with its
    long side along the target's. ``at``: a table position (x, y) or (x, y, yaw). The
    hand then opens and rises by ``retreat``. A placement that succeeds reports where it
    put the object (:func:`resting_estimate`).
    """
    outcome, resting = _place(arm, obj, on, at, obstacles)
    return SkillResult.moving(outcome, obj, resting)


def _place(
    arm: Arm, obj: str, on: ObjectEstimate | None, at: Sequence[float] | None,
    obstacles: Mapping[str, ObjectEstimate] | None,
) -> tuple[ActionOutcome, ObjectEstimate | None]:
    """:func:`place`'s outcome and, where it succeeded, the placed object's resting estimate."""
    if (on is None) == (at is None):
        raise ValueError("place needs exactly one of on= (a target estimate) or at= (a table x, y[, yaw])")
    target_name = TABLE if on is None else on.name
    run = arm.start(SymbolicAction(ActionKind.PLACE, (obj, target_name)))
    failure = arm.holding_failure(obj)
    if failure is not None:
        return arm.done(run, failure, holding=None if arm.held is None else arm.held.name), None
    held = arm.held
    others = arm.boxes({n: e for n, e in (obstacles or {}).items() if n not in (obj, target_name)})
    held_yaw = wrap_angle(closing_angle(arm.driver.tcp_pose()) + held.yaw_offset)
    if on is not None:
        target = Box.from_estimate(on)
        others[target_name] = target
        surface, spots, yaws = target.top, place_offsets(held.size, target), place_yaws(held.size, held_yaw, target)
    else:
        if len(at) not in (2, 3):
            raise ValueError(f"at= takes (x, y) or (x, y, yaw), got {tuple(at)}")
        surface, spots = 0.0, [np.asarray(at[:2], dtype=np.float64)]
        # Without a yaw asked for, a quarter turn either way is fine too: it lets the
        # hand's long side avoid a tall neighbour.
        turns = [held_yaw, wrap_angle(held_yaw + np.pi / 2), wrap_angle(held_yaw - np.pi / 2)]
        yaws = [float(at[2])] if len(at) == 3 else turns
    if arm.beyond_reach([spots[0][0], spots[0][1], surface]):
        return arm.done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"]), None
    arm.planner.set_obstacles(others)
    attempts: list[PlanResult] = []
    plan = _plan_release(arm, run, held, target_name, surface, spots, yaws, others, attempts)
    if plan is None:
        return arm.plan_failed(run, attempts), None
    segs, down, release, placed = plan
    run.info["methods"] = [s.method for s in segs]
    if not arm.execute(segs, run):
        return arm.done(run, Failure.COLLISION), None
    # Touching down a little early (an estimate a bit high) stops the arm: that is fine.
    run.info["touched_down_early"] = not arm.execute([down], run)
    if not arm.driver.grasping(obj):
        arm.let_go()
        return arm.done(run, Failure.GRASP_SLIPPED), None
    arm.driver.set_gripper(arm.robot.gripper_open, arm.config.open_steps)
    arm.let_go()
    # The object now stands where it was put: an obstacle for the way out.
    arm.planner.set_obstacles({**others, obj: placed})
    with arm.planner.ignoring([obj]):
        arm.retreat(release, run)
    arm.park(run)
    return arm.done(run), resting_estimate(arm.config, held, placed, surface, on)


def resting_estimate(
    config: SkillConfig, held: Held, placed: Box, surface: float, support: ObjectEstimate | None,
) -> ObjectEstimate:
    """Where a placement leaves the object, as the skill knows it (never read from the
    simulator): the released box come down onto the surface it was lowered to (the
    target's estimated top, or the table), its size the one the hand believes it holds.

    The covariance is the placement's measured execution error
    (:attr:`~nesy_maniskill.skills.config.SkillConfig.place_std`) and, the resting height
    being the support's estimated top, the support's own height variance on z. The
    visibility is 0: no camera has seen it there yet.
    """
    cov = np.diag(np.square(np.asarray(config.place_std, dtype=np.float64)))
    if support is not None and support.covariance is not None:
        cov[2, 2] += support.covariance[2][2]
    position = (placed.center[0], placed.center[1], surface + held.size[2] / 2)
    return ObjectEstimate(held.name, position, held.size, placed.yaw, visibility=0.0, covariance=cov)


def _plan_release(
    arm: Arm, run: Run, held: Held, target_name: str, surface: float, spots: Sequence[np.ndarray],
    yaws: Sequence[float], others: Mapping[str, Box], attempts: list[PlanResult],
) -> tuple[list[Trajectory], Trajectory, sapien.Pose, Box] | None:
    """The first release option that plans: the transit above it and the descent onto it.

    Straight placements first; slightly tilted ones (about the closing axis, through the
    object's centre, released a little higher) only where those are out of reach; off
    centre (still on the target) only where the centre cannot be reached at all. Returns
    the transit, the descent, the release TCP pose and the placed object's box.
    """
    cfg, planner = arm.config, arm.planner
    carry_z = arm.carry_z(others, held.hang)
    q0 = arm.driver.arm_qpos()
    closing_in_obj = held.in_tcp.to_transformation_matrix()[:3, :3].T @ np.array([0.0, 1.0, 0.0])
    tilts = (0.0, cfg.place_tilt, -cfg.place_tilt)
    for xy, yaw, tilt in [(xy, yaw, t) for xy in spots for t in tilts for yaw in yaws]:
        lift = np.sin(abs(tilt)) * max(held.size[:2]) / 2
        obj_pose = sapien.Pose(
            [xy[0], xy[1], surface + held.size[2] / 2 + cfg.release_gap + lift],
            [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)],
        )
        if tilt:
            axis = closing_in_obj * np.sin(tilt / 2)
            obj_pose = obj_pose * sapien.Pose(q=[np.cos(tilt / 2), *axis])
        release = obj_pose * held.in_tcp.inv()
        pre = sapien.Pose([release.p[0], release.p[1], release.p[2] + cfg.approach], release.q)
        segs, res = arm.transit(q0, pre, carry_z)
        attempts.append(res)
        if not res.ok:
            continue
        with planner.ignoring([target_name]), planner.tight(cfg.contact_margin):
            down = planner.cartesian(segs[-1].final, release)
        if down is None:
            attempts.append(PlanResult(None, Failure.PLANNING_TIMEOUT.value, f"descent: {planner.last_line_failure}",
                                       frozenset(planner.last_blockers)))
            continue
        run.info["release"] = {"yaw": yaw, "tilt": tilt, "xy": [float(xy[0]), float(xy[1])]}
        return segs, down, release, Box(tuple(map(float, obj_pose.p)), held.size, yaw)
    return None


def table_spots(arm: Arm, obj: str, estimates: Mapping[str, ObjectEstimate]) -> list[tuple[float, float]]:
    """Free table positions for the held object ``obj`` given the other estimates, best first.

    The footprint is taken square (its longer side both ways), so any yaw fits; spots
    near where the object was picked come first (there was room there before).
    """
    held = arm.held
    if held is None or held.name != obj:
        return []
    others = [Box.from_estimate(e) for n, e in estimates.items() if n != obj]
    side = max(held.size[:2])
    box = Box((0.0, 0.0, held.size[2] / 2), (side, side, held.size[2]))
    return free_table_spots(box, others, arm.config.table_region, prefer=held.picked_at)


def place_on_table(arm: Arm, obj: str, estimates: Mapping[str, ObjectEstimate]) -> SkillResult:
    """``place(obj, table)``: up to :data:`TABLE_TRIES` spread-out free spots, nearest the
    pick first, until one is placed or fails for another reason than planning."""
    run = arm.start(SymbolicAction(ActionKind.PLACE, (obj, TABLE)))
    failure = arm.holding_failure(obj)
    if failure is not None:
        return SkillResult(arm.done(run, failure))
    spots = table_spots(arm, obj, estimates)
    if not spots:
        return SkillResult(arm.done(run, Failure.NO_FREE_SPOT))
    tries: list[tuple[float, float]] = []
    for spot in spots:
        if all(np.hypot(spot[0] - t[0], spot[1] - t[1]) > SPOT_SPREAD for t in tries):
            tries.append(spot)
        if len(tries) == TABLE_TRIES:
            break
    for spot in tries:
        # Only attempts that never moved the arm are followed by another, so the last
        # one's report of what moved is the call's.
        result = place(arm, obj, at=spot, obstacles=estimates)
        outcome = result.outcome
        if outcome.success or outcome.failure not in (Failure.UNREACHABLE, Failure.PLANNING_TIMEOUT):
            break
    run.info.update(outcome.info, spot=spot)
    return replace(result, outcome=arm.done(run, None if outcome.success else outcome.failure))
