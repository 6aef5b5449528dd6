"""The motion-planned skills: pick, place, push, look closer, and the symbolic-action dispatcher.

Skills act on *estimates* (:class:`~nesy_maniskill.symbolic.atoms.ObjectEstimate`: what
perception believes), never on the simulator's object poses. What a skill may sense is
what a real arm senses: its own joint positions (a blocked motion shows as a tracking
error, reported as ``collision``) and whether the fingers squeeze something (ManiSkill's
``agent.is_grasping``, which reads finger contact forces: it stands in for a gripper's
width/force sensing). Every skill returns an :class:`ActionOutcome` and never raises for
physical failures; only misuse (unknown names, contradictory arguments) raises.

Speed: ``env.step`` evaluates the task and builds observations after every control
step, which here costs about ten times the physics, and ManiSkill's controller spends
more time in Python than the physics takes. The skills therefore write the PD joint
targets straight into PhysX (what the ``pd_joint_pos`` controllers would write: arm
targets as given, both fingers at the gripper action mapped onto [lower, upper], plus the
planned joint velocities as velocity targets, as ``pd_joint_pos_vel`` would) and step the
scene themselves, counting the steps in the env's ``elapsed_steps``. Images are
rendered only by :meth:`SkillLibrary.look_closer`, through ``env.capture``. Set
``SkillConfig(step_through_env=True)`` when a wrapper (a recorder) must see every step.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import sapien

from nesy_maniskill.skills.geometry import (
    Box,
    by_wrist_turn,
    closing_angle,
    free_table_spots,
    grasp_angles,
    grasp_tcp_height,
    look_at_pose,
    place_offsets,
    place_yaws,
    push_aside,
    push_path,
    tilted_quat,
    top_down_quat,
    unit2,
    wrap_angle,
)
from nesy_maniskill.skills.motion import ArmPlanner, PlanResult, Trajectory
from nesy_maniskill.skills.robots import RobotConfig, robot_config
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate
from nesy_maniskill.tasks.base import SCENE_CAMERA, WRIST_CAMERA
from nesy_maniskill.tasks.scenes import TABLE_REGION


class Failure(StrEnum):
    """Why a skill failed: the fixed vocabulary of :attr:`ActionOutcome.failure`."""

    UNREACHABLE = "unreachable"  # no collision-free arm configuration reaches the pose
    PLANNING_TIMEOUT = "planning_timeout"  # reachable, but no collision-free path was found in time
    COLLISION = "collision"  # the arm was blocked while moving (tracking error)
    GRASP_MISSED = "grasp_missed"  # the fingers closed on nothing
    GRASP_SLIPPED = "grasp_slipped"  # the object was lost after it had been grasped
    NOT_HOLDING = "not_holding"  # place asked for an object the hand does not hold
    ALREADY_HOLDING = "already_holding"  # pick/push asked for while the hand is full
    TOO_WIDE = "too_wide"  # no side of the object fits between the open fingers
    NO_FREE_SPOT = "no_free_spot"  # place on the table found no free space
    MISSED_TARGET = "missed_target"  # reported success, but the object is not where asked (benchmarks)


@dataclass(frozen=True)
class SkillConfig:
    """Tunable numbers of the skills (m, rad, control steps)."""

    grasp_depth: float = 0.025  # how far below the top of a tall object the TCP closes
    width_margin: float = 0.008  # an object side must be this much narrower than the opening
    clearance: float = 0.05  # vertical clearance over every estimated object while carrying
    release_gap: float = 0.008  # gap between the held object's bottom and the surface at release
    retreat: float = 0.08  # how far the hand rises after releasing
    approach: float = 0.06  # the hand comes down onto a grasp / release / push from this high above
    lift: float = 0.12  # how far a grasped object is lifted straight up
    contact_margin: float = 0.004  # obstacle margin for those last straight centimetres
    reach_tilt: float = 0.4  # grasps at the edge of the workspace may tilt this much (rad)
    reach_roll: float = 0.25  # the last resort there: a grasp rolled about the TCP x axis (rad)
    place_tilt: float = 0.15  # and placements this much (the object tilts with the hand)
    max_tcp_z: float = 0.62  # carrying heights are capped here (reach)
    view_height: float = 0.16  # wrist camera height above the object's top for look_closer
    view_tilt: float = 0.5  # the tilted fallback viewpoint's angle from vertical
    close_steps: int = 10
    open_steps: int = 6
    settle_steps: int = 3  # control steps held at the end of every motion before checking it
    tracking_tol: float = 0.06  # max joint error (rad) after settling; more means blocked
    planning_margin: float = 0.01  # obstacle boxes are grown by this for planning
    rrt_time: float = 1.0  # seconds per RRTConnect query
    park: bool = True  # end each skill out of the scene camera's view
    park_position: tuple[float, float, float] = (-0.30, 0.0, 0.45)
    table_region: tuple[tuple[float, float], tuple[float, float]] = TABLE_REGION
    step_through_env: bool = False


@dataclass(frozen=True)
class Held:
    """What the hand believes it holds, from the estimate at grasp time."""

    name: str
    size: tuple[float, float, float]
    in_tcp: sapien.Pose  # object centre pose in the TCP frame
    yaw_offset: float  # object yaw minus the TCP closing angle
    hang: float  # how far the object's bottom hangs below the TCP
    picked_at: tuple[float, float]  # where it was picked (x, y): free table nearby is likely


@dataclass
class _Run:
    """Book-keeping of one skill call."""

    action: SymbolicAction
    t0: float = field(default_factory=time.perf_counter)
    steps0: int = 0
    info: dict[str, Any] = field(default_factory=dict)


class SkillLibrary:
    """Skills for one env and one robot; see the module docstring for what they sense.

    ``env`` is a NeSy stacking env (or any ManiSkill env with ``objects`` and ``capture``)
    in control mode ``pd_joint_pos``; ``robot`` defaults to the env's robot uid.
    """

    CONTROL_MODE = "pd_joint_pos"

    def __init__(self, env, robot: str | RobotConfig | None = None, config: SkillConfig | None = None) -> None:
        self.outer_env = env
        self.env = env.unwrapped
        if self.env.control_mode != self.CONTROL_MODE:
            raise ValueError(
                f"skills need control_mode={self.CONTROL_MODE!r}, the env uses {self.env.control_mode!r}"
            )
        if robot is None:
            robot = self.env.robot_uids
        self.robot = robot if isinstance(robot, RobotConfig) else robot_config(robot)
        if self.robot.uid != self.env.robot_uids:
            raise ValueError(f"skills configured for {self.robot.uid!r} but the env runs {self.env.robot_uids!r}")
        self.config = config or SkillConfig()
        self.agent = self.env.agent
        art = self.agent.robot
        self.planner = ArmPlanner(
            self.robot,
            [link.get_name() for link in art.get_links()],
            [j.get_name() for j in art.get_active_joints()],
            art.pose.sp,
            self.env.control_timestep,
            margin=self.config.planning_margin,
            rrt_time=self.config.rrt_time,
        )
        self._arm_joints, self._finger_joints, self._finger_range = self._drives()
        self.held: Held | None = None
        self.steps = 0  # control steps taken by all skills so far
        self._gripper = self.robot.gripper_open
        self._last_target: np.ndarray | None = None
        self._tcp_to_camera: sapien.Pose | None = None

    def _drives(self) -> tuple[list, list, tuple[float, float]]:
        """The PhysX joints behind the arm and gripper controllers, checked to be plain PD."""
        ctrl = getattr(self.agent.controller, "controllers", {})
        arm, grip = ctrl.get("arm"), ctrl.get("gripper")
        ok = (
            arm is not None and grip is not None
            and type(arm).__name__ == "PDJointPosController"
            and not (arm.config.use_delta or arm.config.use_target or arm.config.interpolate or arm.config.normalize_action)
            and type(grip).__name__ in ("PDJointPosController", "PDJointPosMimicController")
            and grip.config.normalize_action and not grip.config.use_delta
            and len(arm.joints) == self.robot.arm_dof
        )
        if not ok:
            raise ValueError(
                f"robot {self.robot.uid!r}: the skills drive a plain absolute 'arm' PD controller and a "
                "normalised 'gripper' PD controller; this controller layout differs"
            )
        return (
            [j._objs[0] for j in arm.joints],
            [j._objs[0] for j in grip.joints],
            (float(grip.config.lower), float(grip.config.upper)),
        )

    # ================================================================== sensing
    def arm_qpos(self) -> np.ndarray:
        return self.agent.robot.get_qpos()[0, : self.robot.arm_dof].cpu().numpy().astype(np.float64)

    def finger_qpos(self) -> np.ndarray:
        """Finger joint positions (m): the gripper's width reading."""
        return self.agent.robot.get_qpos()[0, self.robot.arm_dof :].cpu().numpy().astype(np.float64)

    def tcp_pose(self) -> sapien.Pose:
        return self.agent.tcp.pose.sp

    def grasping(self, name: str) -> bool:
        """The tactile signal: both fingers press on the named object."""
        return bool(self.agent.is_grasping(self.env.objects[name])[0])

    def _check_held(self) -> bool:
        """Drop the belief in a held object the fingers no longer feel (it fell, or a reset)."""
        if self.held is not None and not self.grasping(self.held.name):
            self.held = None
            self.planner.release()
        return self.held is not None

    # ================================================================== stepping
    def _step(self, arm_q: np.ndarray, arm_v: np.ndarray | None = None) -> None:
        """One control step towards ``arm_q``; ``arm_v`` (the planned joint velocity) becomes
        the drives' velocity target, so the PD damping follows the motion instead of
        braking it (without it Panda's gains lag ~0.1 rad behind at 1 rad/s)."""
        if self.config.step_through_env:
            self.outer_env.step(np.hstack([arm_q, self._gripper]).astype(np.float32))
        else:
            vel = np.zeros(len(arm_q)) if arm_v is None else arm_v
            for joint, target, v in zip(self._arm_joints, arm_q, vel, strict=True):
                joint.set_drive_target(float(target))
                joint.set_drive_velocity_target(float(v))
            lo, hi = self._finger_range
            finger = lo + (float(np.clip(self._gripper, -1.0, 1.0)) + 1.0) / 2.0 * (hi - lo)
            for joint in self._finger_joints:
                joint.set_drive_target(finger)
            for _ in range(self.env._sim_steps_per_control):
                self.env.scene.step()
            self.env._elapsed_steps += 1
        self._last_target = np.asarray(arm_q, dtype=np.float64)
        self.steps += 1

    def _follow(self, traj: Trajectory) -> float:
        """Track a trajectory, hold its end, and return the remaining joint error (rad)."""
        pos = traj.positions
        padded = np.vstack([pos[:1], pos, pos[-1:]])
        vel = (padded[2:] - padded[:-2]) / (2 * self.env.control_timestep)
        vel[-1] = 0.0
        for q, v in zip(pos, vel, strict=True):
            self._step(q, v)
        for _ in range(self.config.settle_steps):
            self._step(traj.final)
        return float(np.max(np.abs(self.arm_qpos() - traj.final)))

    def wait(self, steps: int) -> None:
        """Hold the arm where it was last sent for ``steps`` control steps (let the scene settle)."""
        q = self._hold_q()
        for _ in range(steps):
            self._step(q)

    def settle_and_evaluate(self, max_steps: int = 60, every: int = 10) -> dict:
        """The env's ``evaluate()``, giving a tower just built up to ``max_steps`` control
        steps (3 s) to come to rest, the arm holding still, before "static" counts against it."""
        scored = self.env.evaluate()
        for _ in range(max_steps // every):
            if bool(scored["success"][0]):
                break
            self.wait(every)
            scored = self.env.evaluate()
        return scored

    def _hold_q(self) -> np.ndarray:
        return self.arm_qpos() if self._last_target is None else self._last_target

    def _set_gripper(self, value: float, steps: int) -> None:
        """Command the gripper and hold the arm for ``steps``; opening waits (up to twice as
        long) until the fingers are nearly fully open, as a gripper's width reading tells,
        so that a retreat never drags a released object along."""
        self._gripper = value
        q = self._hold_q()
        for _ in range(steps):
            self._step(q)
        if value == self.robot.gripper_open:
            wide = 0.95 * self._finger_range[1]
            for _ in range(steps):
                if np.all(self.finger_qpos() >= wide):
                    break
                self._step(q)

    # ================================================================== outcomes
    def _start(self, action: SymbolicAction) -> _Run:
        return _Run(action, steps0=self.steps)

    def _done(self, run: _Run, failure: Failure | str | None = None, **info: Any) -> ActionOutcome:
        run.info.update(info)
        return ActionOutcome(
            run.action,
            success=failure is None,
            steps=self.steps - run.steps0,
            seconds=time.perf_counter() - run.t0,
            failure=None if failure is None else str(failure),
            info=run.info,
        )

    @staticmethod
    def _plan_failure(results: Sequence[PlanResult]) -> Failure:
        """Unreachable only if no attempt found any collision-free arm configuration."""
        failures = {r.failure for r in results if not r.ok}
        if failures and failures <= {Failure.UNREACHABLE.value}:
            return Failure.UNREACHABLE
        return Failure.PLANNING_TIMEOUT

    # ================================================================== planning helpers
    def _boxes(self, obstacles: Mapping[str, ObjectEstimate], extra: Mapping[str, Box] | None = None) -> dict[str, Box]:
        boxes = {n: Box.from_estimate(e) for n, e in obstacles.items()}
        boxes.update(extra or {})
        return boxes

    def _beyond_reach(self, point: Sequence[float]) -> bool:
        """A cheap bound before any planning: far-off estimates (a perception outlier) fail
        at once instead of after every grasp option's inverse kinematics has failed."""
        return float(np.linalg.norm(np.asarray(point[:3]) - self.planner.base_pose.p)) > self.robot.reach

    def _carry_z(self, boxes: Mapping[str, Box], hang: float) -> float:
        """TCP height at which the hand (and what hangs below it) clears every estimated object."""
        top = max([b.top for b in boxes.values()] + [0.0])
        return min(top + self.config.clearance + hang, self.config.max_tcp_z)

    def _transit(self, start_q: np.ndarray, goal: sapien.Pose, carry_z: float) -> tuple[list[Trajectory], PlanResult]:
        """Collision-free motion to ``goal``: straight if possible, else up-across, else RRT."""
        direct = self.planner.cartesian(start_q, goal)
        if direct is not None:
            return [direct], PlanResult(direct)
        tcp = self.planner.tcp_pose(start_q)
        if tcp.p[2] < carry_z - 1e-3:
            up = self.planner.cartesian(start_q, sapien.Pose([tcp.p[0], tcp.p[1], carry_z], tcp.q))
            if up is not None:
                across = self.planner.cartesian(up.final, sapien.Pose([goal.p[0], goal.p[1], carry_z], goal.q))
                if across is not None:
                    down = self.planner.cartesian(across.final, goal) if goal.p[2] < carry_z - 1e-3 else None
                    if down is not None:
                        return [up, across, down], PlanResult(down)
                    if goal.p[2] >= carry_z - 1e-3:
                        return [up, across], PlanResult(across)
        res = self.planner.to_pose(start_q, goal)
        return ([res.trajectory] if res.ok else []), res

    def _execute(self, segments: Sequence[Trajectory], run: _Run) -> bool:
        """Follow segments in order; False (and ``info['blocked']``) when the arm was stopped."""
        for i, seg in enumerate(segments):
            err = self._follow(seg)
            if err > self.config.tracking_tol:
                run.info["blocked"] = {"segment": i, "method": seg.method, "joint_error": err}
                return False
        return True

    def _park(self, run: _Run) -> None:
        if not self.config.park:
            return
        q = self.arm_qpos()
        angle = by_wrist_turn([-np.pi / 2, np.pi / 2], closing_angle(self.tcp_pose()))[0]
        pose = sapien.Pose(list(self.config.park_position), top_down_quat(angle))
        res = self.planner.to_pose(q, pose)
        run.info["parked"] = bool(res.ok and self._execute([res.trajectory], run))

    def _approach_checks(
        self, run: _Run, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None
    ) -> tuple[Box, dict[str, Box], ActionOutcome | None]:
        """What pick and push check before touching ``obj``: an empty hand and reach.

        Returns the object's box, the other objects' boxes (now the planning world's
        obstacles, with ``obj`` itself) and, when the skill must not start, its outcome.
        """
        box = Box.from_estimate(estimate)
        if self._check_held():
            return box, {}, self._done(run, Failure.ALREADY_HOLDING, holding=self.held.name)
        if self._beyond_reach(box.center):
            return box, {}, self._done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"])
        others = self._boxes({n: e for n, e in (obstacles or {}).items() if n != obj})
        self.planner.set_obstacles({**others, obj: box})
        return box, others, None

    # ================================================================== pick
    def pick(
        self,
        obj: str,
        estimate: ObjectEstimate,
        obstacles: Mapping[str, ObjectEstimate] | None = None,
    ) -> ActionOutcome:
        """Top-down grasp across the estimate's shortest side, then lift clear of everything.

        ``obstacles`` are the other objects' estimates (collision boxes). The grasp closes
        ``grasp_depth`` below the top of tall objects and at mid-height of flat ones. When no
        grasp can be planned because the hand would hit neighbours, ``info["blocked_by"]``
        names them (a caller may push the object away from them and try again).
        """
        run = self._start(SymbolicAction(ActionKind.PICK, (obj,)))
        cfg, hand = self.config, self.robot.hand
        box, others, refused = self._approach_checks(run, obj, estimate, obstacles)
        if refused is not None:
            return refused
        q0 = self.arm_qpos()
        angles = grasp_angles(box, closing_angle(self.tcp_pose()), hand.max_opening - cfg.width_margin)
        if not angles:
            return self._done(run, Failure.TOO_WIDE, size=box.size)
        approach_z = self._carry_z({**others, obj: box}, hand.tip_below_tcp)
        attempts: list[PlanResult] = []
        plan = None
        # Shallower grasps come second (they keep the palm above a taller neighbour), tilted
        # ones last (they reach farther than straight-down ones).
        # Rolled grasps (about the TCP x axis) are the last resort at the very edge of reach:
        # the pads meet the faces at an angle and the object turns in the hand to lie flat
        # against them, which the held pose below accounts for.
        options = [(d, 0.0, 0.0) for d in (cfg.grasp_depth, cfg.grasp_depth / 2)]
        options += [(cfg.grasp_depth, t, 0.0) for t in (cfg.reach_tilt, -cfg.reach_tilt)]
        options += [(cfg.grasp_depth, 0.0, r) for r in (cfg.reach_roll, -cfg.reach_roll)]
        for depth, tilt, roll in options:
            # a rolled hand lowers one finger tip: raise the grasp to keep it off the support
            tcp_z = grasp_tcp_height(box, hand.tip_below_tcp, depth) + np.sin(abs(roll)) * hand.max_opening / 2
            for angle in angles:
                unrolled = sapien.Pose([box.center[0], box.center[1], tcp_z], tilted_quat(angle, tilt))
                grasp = unrolled * sapien.Pose(q=[np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0])
                quat = grasp.q
                pre = sapien.Pose([box.center[0], box.center[1], max(box.top + hand.tip_below_tcp + cfg.approach, tcp_z)], quat)
                segs, res = self._transit(q0, pre, approach_z)
                attempts.append(res)
                if not res.ok:
                    continue
                with self.planner.ignoring([obj]), self.planner.tight(cfg.contact_margin):
                    down = self.planner.cartesian(segs[-1].final, grasp)
                    lift = None if down is None else self._lift(down.final, grasp)
                if down is None or lift is None:
                    blockers = sorted(self.planner.last_blockers)
                    run.info.setdefault("blocked_by", set()).update(blockers)
                    attempts.append(PlanResult(None, Failure.PLANNING_TIMEOUT.value, f"descent or lift collides with {blockers}"))
                    continue
                plan = (segs, down, lift, unrolled, angle, tcp_z - box.bottom)
                run.info["grasp"] = {"depth": depth, "tilt": tilt, "roll": roll, "closing_angle": angle, "tcp_z": tcp_z}
                break
            if plan is not None:
                break
        if plan is None:
            return self._done(run, self._plan_failure(attempts), details=[r.detail for r in attempts if not r.ok])
        run.info.pop("blocked_by", None)
        segs, down, lift, unrolled, angle, hang = plan
        run.info["methods"] = [s.method for s in segs]
        if not self._execute([*segs, down], run):
            return self._done(run, Failure.COLLISION)
        self._set_gripper(self.robot.gripper_closed, cfg.close_steps)
        if not self.grasping(obj):
            self._set_gripper(self.robot.gripper_open, cfg.open_steps)
            self._execute([Trajectory(down.positions[::-1], "cartesian")], run)
            return self._done(run, Failure.GRASP_MISSED)
        # Squeezed between the pads the object lies flat against them: it keeps the pose it
        # has relative to the hand without its roll.
        in_tcp = unrolled.inv() * sapien.Pose(list(box.center), [np.cos(box.yaw / 2), 0, 0, np.sin(box.yaw / 2)])
        self.held = Held(obj, box.size, in_tcp, wrap_angle(box.yaw - angle), hang, (box.center[0], box.center[1]))
        self.planner.hold(np.asarray(box.size) - 0.004, in_tcp)
        self._execute([lift], run)  # lifting may lag under load; what matters is the grasp
        if not self.grasping(obj):
            self.held = None
            self.planner.release()
            self._set_gripper(self.robot.gripper_open, cfg.open_steps)
            return self._done(run, Failure.GRASP_SLIPPED)
        self._park(run)
        if not self._check_held():
            return self._done(run, Failure.GRASP_SLIPPED)
        return self._done(run)

    def _lift(self, start_q: np.ndarray, pose: sapien.Pose) -> Trajectory | None:
        """Straight up by ``lift``, or by half of it where the full height is out of reach."""
        for height in (self.config.lift, self.config.lift / 2):
            up = self.planner.cartesian(start_q, sapien.Pose([pose.p[0], pose.p[1], pose.p[2] + height], pose.q))
            if up is not None:
                return up
        return None

    # ================================================================== place
    def place(
        self,
        obj: str,
        on: ObjectEstimate | None = None,
        at: Sequence[float] | None = None,
        obstacles: Mapping[str, ObjectEstimate] | None = None,
    ) -> ActionOutcome:
        """Put the held object down on a target object (``on``) or on the table (``at``).

        ``on``: the target's estimate; the object is lowered until its bottom is
        ``release_gap`` above the target's estimated top (position.z + size.z / 2), with its
        long side along the target's. ``at``: a table position (x, y) or (x, y, yaw). The
        hand then opens and rises by ``retreat``.
        """
        if (on is None) == (at is None):
            raise ValueError("place needs exactly one of on= (a target estimate) or at= (a table x, y[, yaw])")
        target_name = TABLE if on is None else on.name
        run = self._start(SymbolicAction(ActionKind.PLACE, (obj, target_name)))
        cfg = self.config
        failure = self._holding_failure(obj)
        if failure is not None:
            return self._done(run, failure, holding=None if self.held is None else self.held.name)
        held = self.held
        others = self._boxes({n: e for n, e in (obstacles or {}).items() if n not in (obj, target_name)})
        tcp_now = self.tcp_pose()
        held_yaw = wrap_angle(closing_angle(tcp_now) + held.yaw_offset)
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
        if self._beyond_reach([spots[0][0], spots[0][1], surface]):
            return self._done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"])
        self.planner.set_obstacles(others)
        carry_z = self._carry_z(others, held.hang)
        q0 = self.arm_qpos()
        attempts: list[PlanResult] = []
        plan = None
        # Straight placements first; slightly tilted ones (about the closing axis, through the
        # object's centre, released a little higher) only where those are out of reach; off
        # centre (still on the target) only where the centre cannot be reached at all.
        closing_in_obj = held.in_tcp.to_transformation_matrix()[:3, :3].T @ np.array([0.0, 1.0, 0.0])
        tilts = (0.0, cfg.place_tilt, -cfg.place_tilt)
        options = [(xy, yaw, t) for xy in spots for t in tilts for yaw in yaws]
        for xy, yaw, tilt in options:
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
            segs, res = self._transit(q0, pre, carry_z)
            attempts.append(res)
            if not res.ok:
                continue
            with self.planner.ignoring([target_name]), self.planner.tight(cfg.contact_margin):
                down = self.planner.cartesian(segs[-1].final, release)
            if down is None:
                attempts.append(PlanResult(None, Failure.PLANNING_TIMEOUT.value, f"descent: {self.planner.last_line_failure}"))
                continue
            plan = (segs, down, release)
            run.info["release"] = {"yaw": yaw, "tilt": tilt, "xy": [float(xy[0]), float(xy[1])]}
            break
        if plan is None:
            return self._done(run, self._plan_failure(attempts), details=[r.detail for r in attempts if not r.ok])
        segs, down, release = plan
        run.info["methods"] = [s.method for s in segs]
        if not self._execute(segs, run):
            return self._done(run, Failure.COLLISION)
        # Touching down a little early (an estimate a bit high) stops the arm: that is fine.
        run.info["touched_down_early"] = not self._execute([down], run)
        if not self.grasping(obj):
            self.held = None
            self.planner.release()
            return self._done(run, Failure.GRASP_SLIPPED)
        self._set_gripper(self.robot.gripper_open, cfg.open_steps)
        self.held = None
        self.planner.release()
        # The object now stands where it was put: an obstacle for the way out.
        placed = Box(tuple(map(float, obj_pose.p)), held.size, yaw)
        self.planner.set_obstacles({**others, obj: placed})
        with self.planner.ignoring([obj]):
            self._retreat(release, run)
        self._park(run)
        return self._done(run)

    def _holding_failure(self, obj: str) -> Failure | None:
        """Why ``obj`` cannot be placed now: it slipped out, or another (or nothing) is held."""
        was_held = self.held is not None and self.held.name == obj
        if not self._check_held() or self.held.name != obj:
            return Failure.GRASP_SLIPPED if was_held else Failure.NOT_HOLDING
        return None

    def _retreat(self, pose: sapien.Pose, run: _Run) -> None:
        """Straight up from ``pose`` (never sideways: open fingers still straddle the object),
        by ``retreat`` or, where that is out of reach, by half of it."""
        q = self.arm_qpos()
        with self.planner.ignoring(sorted(self.planner.colliding_obstacles(q))):
            for height in (self.config.retreat, self.config.retreat / 2):
                up = self.planner.cartesian(q, sapien.Pose([pose.p[0], pose.p[1], pose.p[2] + height], pose.q))
                if up is not None:
                    run.info["retreated"] = self._execute([up], run)
                    return
        run.info["retreated"] = False

    # ================================================================== push
    def push(
        self,
        obj: str,
        estimate: ObjectEstimate,
        direction: Sequence[float],
        distance: float,
        obstacles: Mapping[str, ObjectEstimate] | None = None,
        hidden: str = TABLE,
    ) -> ActionOutcome:
        """Push the object ``distance`` along a horizontal ``direction`` with the closed fingers.

        The outcome's action is ``push_obstacle(obj, hidden)``: the object the push is meant
        to uncover (the table when the push is for its own sake).
        """
        run = self._start(SymbolicAction(ActionKind.PUSH_OBSTACLE, (obj, hidden)))
        cfg, hand = self.config, self.robot.hand
        box, others, refused = self._approach_checks(run, obj, estimate, obstacles)
        if refused is not None:
            return refused
        d = unit2(direction)
        path = push_path(box, d, distance, hand.finger_half_thickness, hand.tip_below_tcp, closing_angle(self.tcp_pose()))
        approach_z = self._carry_z({**others, obj: box}, hand.tip_below_tcp)
        end_box = box.moved([box.center[0] + d[0] * distance, box.center[1] + d[1] * distance, box.center[2]])
        q0 = self.arm_qpos()
        attempts: list[PlanResult] = []
        plan = None
        for angle in path.closing_angles:
            quat = top_down_quat(angle)
            start = sapien.Pose([path.start[0], path.start[1], path.tcp_z], quat)
            end = sapien.Pose([path.end[0], path.end[1], path.tcp_z], quat)
            pre_z = max(box.top + hand.tip_below_tcp + cfg.approach / 2, path.tcp_z + cfg.approach)
            segs, res = self._transit(q0, sapien.Pose([path.start[0], path.start[1], pre_z], quat), approach_z)
            attempts.append(res)
            if not res.ok:
                continue
            with self.planner.tight(cfg.contact_margin):
                down = self.planner.cartesian(segs[-1].final, start)
                with self.planner.ignoring([obj]):
                    stroke = None if down is None else self.planner.cartesian(down.final, end)
            if stroke is None:
                attempts.append(PlanResult(None, Failure.PLANNING_TIMEOUT.value, "descent or push stroke collides"))
                continue
            plan = ([*segs, down], stroke, end)
            break
        if plan is None:
            return self._done(run, self._plan_failure(attempts), details=[r.detail for r in attempts if not r.ok])
        segs, stroke, end = plan
        run.info["methods"] = [s.method for s in segs]
        self._set_gripper(self.robot.gripper_closed, cfg.close_steps)
        if not self._execute(segs, run):
            self._set_gripper(self.robot.gripper_open, cfg.open_steps)
            return self._done(run, Failure.COLLISION)
        pushed = self._execute([stroke], run)
        self.planner.set_obstacles({**others, obj: end_box})
        with self.planner.ignoring([obj]):
            self._retreat(end, run)
        self._set_gripper(self.robot.gripper_open, cfg.open_steps)
        self._park(run)
        return self._done(run, None if pushed else Failure.COLLISION)

    # ================================================================== look closer
    def tcp_to_camera(self) -> sapien.Pose:
        """The wrist camera's pose in the TCP frame (fixed by the mount: calibration)."""
        if self._tcp_to_camera is None:
            cam = self.env.scene.sensors[WRIST_CAMERA].camera.global_pose
            cam = cam.sp if hasattr(cam, "sp") else cam
            self._tcp_to_camera = self.tcp_pose().inv() * cam
        return self._tcp_to_camera

    def _view_poses(self, box: Box) -> list[sapien.Pose]:
        """TCP poses that put the wrist camera over the object, looking at its top centre."""
        cfg = self.config
        target = np.array([box.center[0], box.center[1], box.top])
        cam_to_tcp = self.tcp_to_camera().inv()
        current = closing_angle(self.tcp_pose())
        toward_robot = unit2(np.asarray(self.planner.base_pose.p[:2]) - target[:2])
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

    def look_closer(
        self,
        obj: str,
        estimate: ObjectEstimate,
        obstacles: Mapping[str, ObjectEstimate] | None = None,
        cameras: Sequence[str] = (WRIST_CAMERA, SCENE_CAMERA),
    ) -> ActionOutcome:
        """Bring the wrist camera close above the object and render ``cameras`` there.

        The views are in ``outcome.info["capture"]`` (``env.capture``'s :class:`CameraCapture` per camera),
        the camera pose used in ``info["camera_pose"]``. A straight-down view from
        ``view_height`` above the estimated top is tried first, then higher and tilted ones.
        """
        run = self._start(SymbolicAction(ActionKind.LOOK_CLOSER, (obj,)))
        box = Box.from_estimate(estimate)
        if self._beyond_reach(box.center):
            return self._done(run, Failure.UNREACHABLE, details=["beyond the robot's reach"])
        others = self._boxes({n: e for n, e in (obstacles or {}).items() if n != obj})
        self.planner.set_obstacles({**others, obj: box})
        hang = self.held.hang if self._check_held() else self.robot.hand.tip_below_tcp
        carry_z = self._carry_z({**others, obj: box}, hang)
        q0 = self.arm_qpos()
        attempts: list[PlanResult] = []
        for pose in self._view_poses(box):
            segs, res = self._transit(q0, pose, carry_z)
            attempts.append(res)
            if res.ok:
                break
        else:
            return self._done(run, self._plan_failure(attempts), details=[r.detail for r in attempts if not r.ok])
        run.info["methods"] = [s.method for s in segs]
        if not self._execute(segs, run):
            return self._done(run, Failure.COLLISION)
        run.info["capture"] = self.env.capture(tuple(cameras))
        run.info["camera_pose"] = self.tcp_pose() * self.tcp_to_camera()
        self._park(run)
        return self._done(run)

    # ================================================================== symbolic actions
    def scene_camera_xy(self) -> np.ndarray:
        cam = self.env.scene.sensors[SCENE_CAMERA].camera.global_pose
        cam = cam.sp if hasattr(cam, "sp") else cam
        return np.asarray(cam.p[:2], dtype=np.float64)

    def table_spots(self, obj: str, estimates: Mapping[str, ObjectEstimate]) -> list[tuple[float, float]]:
        """Free table positions for the held object ``obj`` given the other estimates, best first.

        The footprint is taken square (its longer side both ways), so any yaw fits; spots
        near where the object was picked come first (there was room there before).
        """
        if self.held is None or self.held.name != obj:
            return []
        others = [Box.from_estimate(e) for n, e in estimates.items() if n != obj]
        side = max(self.held.size[:2])
        box = Box((0.0, 0.0, self.held.size[2] / 2), (side, side, self.held.size[2]))
        return free_table_spots(box, others, self.config.table_region, prefer=self.held.picked_at)

    def execute(self, action: SymbolicAction, estimates: Mapping[str, ObjectEstimate]) -> ActionOutcome:
        """Run a symbolic action with the skills, on the given estimates of every object.

        ``pick(x)``, ``place(x, y)`` (on y's estimate), ``place(x, table)`` (a free table
        spot, nearest the pick first, up to four tried), ``look_closer(x)`` and
        ``push_obstacle(o, x)`` (o pushed sideways off the scene camera's line of sight
        to x).
        """
        unknown = [a for a in action.args if a != TABLE and a not in estimates]
        if action.kind is ActionKind.PLACE and action.args[0] not in estimates:
            unknown.remove(action.args[0])  # the held object's old estimate is not needed
        if unknown:
            raise ValueError(f"{action}: no estimate for {unknown}; estimated objects: {sorted(estimates)}")
        kind, args = action.kind, action.args
        if kind is ActionKind.PICK:
            return self.pick(args[0], estimates[args[0]], estimates)
        if kind is ActionKind.LOOK_CLOSER:
            return self.look_closer(args[0], estimates[args[0]], estimates)
        if kind is ActionKind.PUSH_OBSTACLE:
            obstacle, hidden = args
            direction, distance = push_aside(
                self.scene_camera_xy(), Box.from_estimate(estimates[hidden]), Box.from_estimate(estimates[obstacle]),
                self.config.table_region,
            )
            return self.push(obstacle, estimates[obstacle], direction, distance, estimates, hidden=hidden)
        obj, target = args
        if target != TABLE:
            return self.place(obj, on=estimates[target], obstacles=estimates)
        run = self._start(action)
        failure = self._holding_failure(obj)
        if failure is not None:
            return self._done(run, failure)
        spots = self.table_spots(obj, estimates)
        if not spots:
            return self._done(run, Failure.NO_FREE_SPOT)
        tries: list[tuple[float, float]] = []
        for spot in spots:  # spread out: neighbouring grid cells fail for the same reason
            if all(np.hypot(spot[0] - t[0], spot[1] - t[1]) > 0.1 for t in tries):
                tries.append(spot)
            if len(tries) == 4:
                break
        for spot in tries:
            outcome = self.place(obj, at=spot, obstacles=estimates)
            if outcome.success or outcome.failure not in (Failure.UNREACHABLE, Failure.PLANNING_TIMEOUT):
                break
        run.info.update(outcome.info, spot=spot)
        return self._done(run, None if outcome.success else outcome.failure)
