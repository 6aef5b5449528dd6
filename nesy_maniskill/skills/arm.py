"""What every skill does with the arm: plan, move, retreat, park, and report.

:class:`Arm` joins the :class:`~nesy_maniskill.skills.driver.Driver` (the simulator side)
and the :class:`~nesy_maniskill.skills.motion.ArmPlanner` (collision-free motions among
the *estimated* object boxes) with the hand's belief in what it holds (:class:`Held`).
Skills act on estimates (what perception believes), never on the simulator's object
poses. A skill's call is booked in a :class:`Run`, which :meth:`Arm.done` turns into its
:class:`~nesy_maniskill.symbolic.actions.ActionOutcome`: physical failures are outcomes,
never exceptions.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sapien

from nesy_maniskill.skills.config import Failure
from nesy_maniskill.skills.driver import Driver
from nesy_maniskill.skills.geometry import Box, by_wrist_turn, closing_angle, top_down_quat
from nesy_maniskill.skills.motion import ArmPlanner, PlanResult, RRTBudget, Trajectory
from nesy_maniskill.symbolic.actions import ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate


@dataclass(frozen=True)
class Held:
    """What the hand believes it holds, from the estimate at grasp time."""

    name: str
    size: tuple[float, float, float]
    in_tcp: sapien.Pose  # object centre pose in the TCP frame
    yaw_offset: float  # object yaw minus the TCP closing angle
    hang: float  # how far the object's bottom hangs below the TCP
    picked_at: tuple[float, float]  # where it was picked (x, y): free table nearby is likely
    # variance (m^2) of its position along the finger faces, from the estimate it was picked
    # on (the fingers centre it across them); None where that estimate stated no covariance
    in_hand_var: float | None = None


@dataclass
class Run:
    """Book-keeping of one skill call."""

    action: SymbolicAction
    t0: float = field(default_factory=time.perf_counter)
    steps0: int = 0
    info: dict[str, Any] = field(default_factory=dict)


class Arm:
    """The driver, the planner and the held-object belief that the skills share; ``seed``
    (the episode's) seeds every random choice of the planner."""

    def __init__(self, driver: Driver, seed: int = 0) -> None:
        self.driver = driver
        self.robot, self.config = driver.robot, driver.config
        art = driver.agent.robot
        self.planner = ArmPlanner(
            self.robot,
            [link.get_name() for link in art.get_links()],
            [j.get_name() for j in art.get_active_joints()],
            art.pose.sp,
            driver.env.control_timestep,
            margin=self.config.planning_margin,
            seed=seed,
            budget=RRTBudget(self.config.rrt_samples, self.config.rrt_tries, self.config.rrt_growth),
        )
        self.held: Held | None = None

    # ------------------------------------------------------------------ the hand
    def grasp(self, held: Held, size: np.ndarray) -> None:
        """Believe ``held`` is in the hand, and plan with a box of ``size`` attached to it."""
        self.held = held
        self.planner.hold(size, held.in_tcp)

    def let_go(self) -> None:
        """Believe the hand empty."""
        self.held = None
        self.planner.release()

    def check_held(self) -> bool:
        """Drop the belief in a held object the fingers no longer feel (it fell, or a reset)."""
        if self.held is not None and not self.driver.grasping(self.held.name):
            self.let_go()
        return self.held is not None

    def holding_failure(self, obj: str) -> Failure | None:
        """Why ``obj`` cannot be placed now: it slipped out, or another (or nothing) is held."""
        was_held = self.held is not None and self.held.name == obj
        if not self.check_held() or self.held.name != obj:
            return Failure.GRASP_SLIPPED if was_held else Failure.NOT_HOLDING
        return None

    # ------------------------------------------------------------------ outcomes
    def start(self, action: SymbolicAction) -> Run:
        return Run(action, steps0=self.driver.steps)

    def done(self, run: Run, failure: Failure | str | None = None, **info: Any) -> ActionOutcome:
        run.info.update(info)
        return ActionOutcome(
            run.action,
            success=failure is None,
            steps=self.driver.steps - run.steps0,
            seconds=time.perf_counter() - run.t0,
            failure=None if failure is None else str(failure),
            info=run.info,
        )

    def plan_failed(self, run: Run, attempts: Sequence[PlanResult]) -> ActionOutcome:
        """The outcome when no attempt could be planned: unreachable only if no attempt found
        any collision-free arm configuration, else a planning timeout. ``info["blocked_by"]``
        gathers the obstacles the attempts found in the way (a caller may move them)."""
        failures = {r.failure for r in attempts if not r.ok}
        failure = Failure.UNREACHABLE if failures and failures <= {Failure.UNREACHABLE.value} else Failure.PLANNING_TIMEOUT
        blockers = set().union(*(r.blockers for r in attempts))
        if blockers:
            run.info.setdefault("blocked_by", set()).update(blockers)
        return self.done(run, failure, details=[r.detail for r in attempts if not r.ok])

    # ------------------------------------------------------------------ planning
    @staticmethod
    def boxes(estimates: Mapping[str, ObjectEstimate]) -> dict[str, Box]:
        return {n: Box.from_estimate(e) for n, e in estimates.items()}

    def beyond_reach(self, point: Sequence[float]) -> bool:
        """A cheap bound before any planning: far-off estimates (a perception outlier) fail
        at once instead of after every grasp option's inverse kinematics has failed."""
        return float(np.linalg.norm(np.asarray(point[:3]) - self.planner.base_pose.p)) > self.robot.reach

    def carry_z(self, boxes: Mapping[str, Box], hang: float) -> float:
        """TCP height at which the hand (and what hangs below it) clears every estimated object."""
        top = max([b.top for b in boxes.values()] + [0.0])
        return min(top + self.config.clearance + hang, self.config.max_tcp_z)

    def approach_checks(
        self, run: Run, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None
    ) -> tuple[Box, dict[str, Box], ActionOutcome | None]:
        """What pick and push check before touching ``obj``: an empty hand and reach.

        Returns the object's box, the other objects' boxes (now the planning world's
        obstacles, with ``obj`` itself) and, when the skill must not start, its outcome.
        """
        box = Box.from_estimate(estimate)
        if self.check_held():
            return box, {}, self.done(run, Failure.ALREADY_HOLDING, holding=self.held.name)
        if self.beyond_reach(box.center):
            return box, {}, self.done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"])
        others = self.boxes({n: e for n, e in (obstacles or {}).items() if n != obj})
        self.planner.set_obstacles({**others, obj: box})
        return box, others, None

    def transit(self, start_q: np.ndarray, goal: sapien.Pose, carry_z: float) -> tuple[list[Trajectory], PlanResult]:
        """Collision-free motion to ``goal``: straight if possible, else up-across, else RRT."""
        planner = self.planner
        direct = planner.cartesian(start_q, goal)
        if direct is not None:
            return [direct], PlanResult(direct)
        tcp = planner.tcp_pose(start_q)
        if tcp.p[2] < carry_z - 1e-3:
            up = planner.cartesian(start_q, sapien.Pose([tcp.p[0], tcp.p[1], carry_z], tcp.q))
            if up is not None:
                across = planner.cartesian(up.final, sapien.Pose([goal.p[0], goal.p[1], carry_z], goal.q))
                if across is not None:
                    down = planner.cartesian(across.final, goal) if goal.p[2] < carry_z - 1e-3 else None
                    if down is not None:
                        return [up, across, down], PlanResult(down)
                    if goal.p[2] >= carry_z - 1e-3:
                        return [up, across], PlanResult(across)
        res = planner.to_pose(start_q, goal)
        return ([res.trajectory] if res.ok else []), res

    # ------------------------------------------------------------------ moving
    def execute(self, segments: Sequence[Trajectory], run: Run) -> bool:
        """Follow segments in order; False (and ``info['blocked']``) when the arm was stopped
        (a tracking error after settling: the arm ran into something)."""
        for i, seg in enumerate(segments):
            err = self.driver.follow(seg)
            if err > self.config.tracking_tol:
                run.info["blocked"] = {"segment": i, "method": seg.method, "joint_error": err}
                return False
        return True

    def retreat(self, pose: sapien.Pose, run: Run) -> None:
        """Straight up from ``pose`` (never sideways: open fingers still straddle the object),
        by ``retreat`` or, where that is out of reach, by half of it."""
        q = self.driver.arm_qpos()
        with self.planner.ignoring(sorted(self.planner.colliding_obstacles(q))):
            for height in (self.config.retreat, self.config.retreat / 2):
                up = self.planner.cartesian(q, sapien.Pose([pose.p[0], pose.p[1], pose.p[2] + height], pose.q))
                if up is not None:
                    run.info["retreated"] = self.execute([up], run)
                    return
        run.info["retreated"] = False

    def park(self, run: Run) -> None:
        """End out of the scene camera's view (``SkillConfig.park``), wrist turned the nearer way."""
        if not self.config.park:
            return
        q = self.driver.arm_qpos()
        angle = by_wrist_turn([-np.pi / 2, np.pi / 2], closing_angle(self.driver.tcp_pose()))[0]
        pose = sapien.Pose(list(self.config.park_position), top_down_quat(angle))
        res = self.planner.to_pose(q, pose)
        run.info["parked"] = bool(res.ok and self.execute([res.trajectory], run))
