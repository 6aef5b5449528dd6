"""Collision-aware arm motion through mplib 0.1.1, for any robot with a :class:`RobotConfig`.

The planning world holds the table and one box per *estimated* object (from perception,
grown by a safety margin). A held object is checked here, as a box carried by the TCP,
against the same boxes: mplib 0.1.1's attached objects are checked against a point cloud
only, and the attached pose it uses lacks the robot's base pose (it is off by the base
offset whenever the base is not at the origin, as in these scenes).

Motions are planned as straight Cartesian lines of the TCP (cheap and predictable: what
mplib's screw motion does, solved waypoint by waypoint with mplib's kinematics) and fall
back to RRTConnect (:mod:`~nesy_maniskill.skills.rrt`) towards several inverse-kinematics
goals when the line collides or leaves the joint limits. Both the IK restarts and the
RRT draw from streams derived from the episode seed and a per-call counter, and the RRT's
budget counts samples (a second try gets a larger budget and a fresh stream): nothing
here reads the clock, so the same episode plans the same motions on any machine.

Failures are reported as values: ``unreachable`` when no collision-free inverse
kinematics exists, ``planning_timeout`` when RRTConnect found no path in its budget.
Either says why where that is cheap to know (:attr:`PlanResult.blockers`: the obstacles
every IK solution or the straight line ran into; a joint limit in the detail), so a
caller can change the scene instead of asking again.

The planning world is kept between calls: boxes are only added, replaced or removed where
an obstacle, its margin or whether it is ignored changed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace

import mplib
import numpy as np
import sapien
from mplib.pymp.collision_detection import fcl
from scipy.spatial.transform import Rotation, Slerp

from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.skills.geometry import Box
from nesy_maniskill.skills.robots import RobotConfig
from nesy_maniskill.skills.rrt import rrt_connect

TABLE = "__table__"
UNREACHABLE = "unreachable"
PLANNING_TIMEOUT = "planning_timeout"
TABLE_BOX = ((-0.50, 0.60), (-0.80, 0.80), 0.10)
"""x range, y range and thickness of the table slab in the planning world: in front of the
robot base (x = -0.615) so that the base links, which stand on the table edge, never count."""


@dataclass(frozen=True)
class Trajectory:
    """Arm joint positions, one row per control step, and how it was planned."""

    positions: np.ndarray  # (T, arm_dof)
    method: str  # "cartesian" or "rrt"

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]

    def __len__(self) -> int:
        return len(self.positions)


@dataclass(frozen=True)
class PlanResult:
    """A trajectory, or why there is none: the failure kind, a detail for people, and the
    obstacles (names, never the table) found in the way, for a caller that would move them."""

    trajectory: Trajectory | None
    failure: str | None = None
    detail: str = ""
    blockers: frozenset[str] = frozenset()

    @property
    def ok(self) -> bool:
        return self.trajectory is not None


@dataclass(frozen=True)
class RRTBudget:
    """How hard RRTConnect tries: ``samples`` on the first try, ``growth`` times more on
    each of the ``tries - 1`` retries (each with a stream of its own) before a timeout."""

    samples: int = 300
    tries: int = 2
    growth: int = 4

    def __post_init__(self) -> None:
        if self.samples < 1 or self.tries < 1 or self.growth < 1:
            raise ValueError(f"an RRT budget needs positive samples, tries and growth: {self}")

    def per_try(self) -> list[int]:
        return [self.samples * self.growth**k for k in range(self.tries)]


def _box_object(box: Box, margin: float) -> fcl.CollisionObject:
    size = np.asarray(box.size, dtype=np.float64) + 2 * margin
    quat = np.array([np.cos(box.yaw / 2), 0.0, 0.0, np.sin(box.yaw / 2)])
    return fcl.CollisionObject(fcl.Box(size), np.asarray(box.center, dtype=np.float64), quat)


def time_parameterize(path: np.ndarray, vel: float, acc: float, dt: float) -> np.ndarray:
    """Resample a joint path into one row per control step with a trapezoidal speed profile.

    The path parameter is the largest joint displacement, so no joint exceeds ``vel``; the
    profile speeds up and slows down at ``acc``. The first row is one step after the start
    and the last row is the path's end (a path that does not move gives its end only).
    """
    path = np.asarray(path, dtype=np.float64)
    seg = np.max(np.abs(np.diff(path, axis=0)), axis=1) if len(path) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    if total < 1e-9:
        return path[-1:].copy()
    if total < vel * vel / acc:  # never reaches full speed: triangular profile
        t_acc = np.sqrt(total / acc)
        duration, vel = 2 * t_acc, acc * t_acc
    else:
        t_acc = vel / acc
        duration = total / vel + t_acc
    t = np.minimum(np.arange(1, int(np.ceil(duration / dt - 1e-9)) + 1) * dt, duration)
    s_t = np.where(
        t < t_acc,
        0.5 * acc * t**2,
        np.where(t > duration - t_acc, total - 0.5 * acc * (duration - t) ** 2, 0.5 * acc * t_acc**2 + vel * (t - t_acc)),
    )
    s_t[-1] = total
    return np.stack([np.interp(s_t, s, path[:, j]) for j in range(path.shape[1])], axis=1)


class ArmPlanner:
    """One mplib planner for one robot, with a planning world built from object estimates."""

    def __init__(
        self,
        robot: RobotConfig,
        link_names: Sequence[str],
        joint_names: Sequence[str],
        base_pose: sapien.Pose,
        time_step: float,
        margin: float = 0.01,
        seed: int = 0,
        budget: RRTBudget = RRTBudget(),
        pos_step: float = 0.015,
        rot_step: float = 0.06,
        max_joint_jump: float = 0.3,
    ) -> None:
        self.robot = robot
        self.time_step = float(time_step)
        self._margin = float(margin)
        self.seed, self.budget = seed, budget
        self._draws = 0  # streams drawn so far: each planning call gets the next one
        self.pos_step, self.rot_step, self.max_joint_jump = float(pos_step), float(rot_step), float(max_joint_jump)
        dof = robot.arm_dof
        self.planner = mplib.Planner(
            urdf=robot.urdf_path,
            srdf=robot.srdf_path,
            user_link_names=list(link_names),
            user_joint_names=list(joint_names),
            move_group=robot.move_group,
            joint_vel_limits=np.full(dof, robot.joint_vel_limit),
            joint_acc_limits=np.full(dof, robot.joint_acc_limit),
        )
        if len(self.planner.move_group_joint_indices) != dof:
            raise ValueError(
                f"robot {robot.uid!r}: mplib's move group {robot.move_group!r} has "
                f"{len(self.planner.move_group_joint_indices)} joints, the config says {dof}"
            )
        self.base_pose = base_pose
        self.planner.set_base_pose(np.hstack([base_pose.p, base_pose.q]))
        self.world = self.planner.planning_world
        (x0, x1), (y0, y1), thick = TABLE_BOX
        self._table = Box(((x0 + x1) / 2, (y0 + y1) / 2, -thick / 2), (x1 - x0, y1 - y0, thick))
        self._boxes: dict[str, Box] = {}
        self._ignored: set[str] = set()
        self._held: tuple[fcl.Box, sapien.Pose] | None = None  # (box, pose in the TCP frame)
        # What mplib's world holds (name -> (box, margin), and its collision objects), and
        # the objects built so far, so a margin or an ignored box toggled back costs nothing.
        self._in_world: dict[str, tuple[Box, float]] = {}
        self._fcl: dict[str, fcl.CollisionObject] = {}
        self._built: dict[tuple[str, Box, float], fcl.CollisionObject] = {}
        self._request = fcl.CollisionRequest()
        self.last_blockers: set[str] = set()  # obstacles that stopped the last failed straight line
        self.last_line_failure = ""  # why the last failed straight line failed, for failure details
        # The planner's own model carries every joint. The fingers are kept open in it: the
        # open hand's envelope contains the closed one's, so plans are safe either way.
        limits = np.asarray(self.planner.joint_limits, dtype=np.float64).reshape(-1, 2)
        self._limits = limits
        arm_idx = list(self.planner.move_group_joint_indices)
        if arm_idx != list(range(dof)):
            raise ValueError(f"robot {robot.uid!r}: the arm joints must come first in the joint order")
        self._fingers = limits[dof:, 1].copy()
        self._revolute = np.array([t.startswith("JointModelR") for t in self.planner.joint_types[:dof]])
        self._joint_names = list(self.planner.user_joint_names[:dof])
        self._sync()

    def _rng(self, purpose: str) -> np.random.Generator:
        """The next planning call's stream: the episode seed, the purpose and a counter."""
        self._draws += 1
        return derive_rng(self.seed, purpose, self._draws)

    # ------------------------------------------------------------------ world
    def set_obstacles(self, boxes: Mapping[str, Box]) -> None:
        """Replace the obstacle boxes (the table stays); unchanged boxes stay in the world."""
        self._boxes = dict(boxes)
        self._ignored = set()
        self._built = {k: v for k, v in self._built.items() if k[0] == TABLE or self._boxes.get(k[0]) == k[1]}
        self._sync()

    def _sync(self) -> None:
        """Make mplib's world hold exactly the active boxes at the current margin, touching
        only the entries that changed."""
        want = {n: (b, self._margin) for n, b in self._boxes.items() if n not in self._ignored}
        if TABLE not in self._ignored:
            want[TABLE] = (self._table, 0.0)
        for name in [n for n in self._in_world if n not in want]:
            self.planner.remove_normal_object(name)
            del self._in_world[name], self._fcl[name]
        for name, (box, margin) in want.items():
            if self._in_world.get(name) == (box, margin):
                continue
            key = (name, box, margin)
            if key not in self._built:
                self._built[key] = _box_object(box, margin)
            self.planner.set_normal_object(name, self._built[key])
            self._in_world[name], self._fcl[name] = (box, margin), self._built[key]

    @contextlib.contextmanager
    def ignoring(self, names: Sequence[str]) -> Iterator[None]:
        """Leave some obstacles (the object being grasped, a placement target) out for a while."""
        added = {n for n in names if n not in self._ignored and (n in self._boxes or n == TABLE)}
        if not added:
            yield
            return
        self._ignored |= added
        self._sync()
        try:
            yield
        finally:
            self._ignored -= added
            self._sync()

    @contextlib.contextmanager
    def tight(self, margin: float) -> Iterator[None]:
        """Plan with a smaller safety margin for a while: the last centimetres of an approach
        pass close to neighbours by design (a flat object beside a tall one)."""
        old = self._margin
        self._margin = min(old, float(margin))
        self._sync()
        try:
            yield
        finally:
            self._margin = old
            self._sync()

    def hold(self, size: Sequence[float], pose_in_tcp: sapien.Pose) -> None:
        """Carry a held object (a box at ``pose_in_tcp``): it is collision-checked from now on."""
        self._held = (fcl.Box(np.asarray(size, dtype=np.float64)), pose_in_tcp)

    def release(self) -> None:
        self._held = None

    def _held_hits(self, arm_q: np.ndarray) -> list[str]:
        """Names of the active obstacles (the table included) the held object overlaps at ``arm_q``."""
        if self._held is None:
            return []
        geom, rel = self._held
        pose = self.tcp_pose(arm_q) * rel
        held = fcl.CollisionObject(geom, pose.p.astype(np.float64), pose.q.astype(np.float64))
        return [n for n, obj in self._fcl.items() if fcl.collide(held, obj, self._request).is_collision()]

    # ------------------------------------------------------------------ queries
    def _full(self, arm_q: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(arm_q, dtype=np.float64), self._fingers])

    def _nearest_turn(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Shift revolute joints by whole turns towards ``ref`` within the limits.

        mplib's IK wraps angles into [lower, lower + 2 pi), which for joints with +-2 pi
        limits (the UR5's) would turn a joint a full revolution for nothing.
        """
        q = q.copy()
        lo, hi = self._limits[: len(q), 0], self._limits[: len(q), 1]
        for i in np.flatnonzero(self._revolute):
            k = np.round((ref[i] - q[i]) / (2 * np.pi))
            cands = q[i] + 2 * np.pi * np.array([k - 1, k, k + 1])
            cands = np.append(cands[(cands >= lo[i]) & (cands <= hi[i])], q[i])
            q[i] = cands[np.argmin(np.abs(cands - ref[i]))]
        return q

    def colliding_obstacles(self, arm_q: np.ndarray) -> set[str]:
        """Obstacles (names) the robot touches at ``arm_q``: a start state may legitimately be
        in contact, e.g. with an object it has just put down."""
        self.world.set_qpos_all(np.asarray(arm_q, dtype=np.float64))
        known = set(self._boxes) | {TABLE}
        names = {c.link_name2 for c in self.world.collide_full() if c.link_name2 in known}
        return names | set(self._held_hits(arm_q))

    def tcp_pose(self, arm_q: np.ndarray) -> sapien.Pose:
        """Forward kinematics of the TCP in the world frame."""
        model = self.planner.pinocchio_model
        model.compute_forward_kinematics(self._full(arm_q))
        p = model.get_link_pose(self.planner.move_group_link_id)
        return self.base_pose * sapien.Pose(p[:3], p[3:])

    def ik(self, pose: sapien.Pose, start_q: np.ndarray, attempts: int = 8) -> list[np.ndarray]:
        """Collision-free arm configurations that put the TCP at ``pose`` (may be empty),
        nearest ``start_q`` first."""
        return list(self.solve_ik(pose, start_q, attempts).free)

    def solve_ik(self, pose: sapien.Pose, start_q: np.ndarray, attempts: int = 8) -> IKSolutions:
        """mplib's IK made repeatable, keeping what stops it.

        As ``mplib.Planner.IK``: pinocchio's CLIK from ``start_q``, then from ``attempts - 1``
        random configurations, each result wrapped into the joint limits and kept when it
        reaches the pose within 1e-3 and lies 0.1 rad from those kept before. The restarts
        are drawn from this call's stream (mplib draws them from the C library's ``rand()``,
        whatever state earlier calls left it in), and solutions that collide, or that need a
        joint beyond its limits, are counted with what they collide with or which joint.
        """
        start_q = np.asarray(start_q, dtype=np.float64)
        goal = self.planner.transform_goal_to_wrt_base(np.hstack([pose.p, pose.q]))
        dof = self.robot.arm_dof
        lo, hi = self._limits[:dof, 0], self._limits[:dof, 1]
        model, ee = self.planner.pinocchio_model, self.planner.move_group_link_id
        inits = [start_q, *self._rng("ik").uniform(lo, hi, (max(0, attempts - 1), dof))]
        found: list[np.ndarray] = []
        beyond: set[str] = set()
        for q0 in inits:
            q, _, _ = model.compute_IK_CLIK(ee, goal, self._full(q0))
            arm = self._wrap(np.asarray(q[:dof], dtype=np.float64))
            if not self._reaches(arm, goal):
                continue
            out = (arm < lo - 1e-3) | (arm > hi + 1e-3)
            if out.any():
                beyond.update(self._joint_names[i] for i in np.flatnonzero(out))
                continue
            arm = self._nearest_turn(arm, start_q)
            if all(np.linalg.norm(arm - f) >= 0.1 for f in found):
                found.append(arm)
        free: list[np.ndarray] = []
        blocked: set[str] = set()
        for arm in found:
            if self._collides(arm):
                blocked |= self.colliding_obstacles(arm)
            else:
                free.append(arm)
        free.sort(key=lambda a: float(np.linalg.norm(a - start_q)))
        return IKSolutions(tuple(free), len(found) - len(free), frozenset(blocked), tuple(sorted(beyond)))

    def _wrap(self, arm: np.ndarray) -> np.ndarray:
        """Revolute joints wrapped into [lower, lower + 2 pi), as ``mplib.Planner.wrap_joint_limit``."""
        lo = self._limits[: len(arm), 0]
        off = arm - lo
        turn = self._revolute & ~((off >= -1e-3) & (off < 0))
        return np.where(turn, arm - 2 * np.pi * np.floor(off / (2 * np.pi)), arm)

    def _reaches(self, arm: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the TCP (in the base frame) is within mplib's 1e-3 of ``goal`` (position and quaternion)."""
        model = self.planner.pinocchio_model
        model.compute_forward_kinematics(self._full(arm))
        p = np.asarray(model.get_link_pose(self.planner.move_group_link_id))
        q_err = min(np.linalg.norm(p[3:] - goal[3:]), np.linalg.norm(p[3:] + goal[3:]))
        return float(np.linalg.norm(p[:3] - goal[:3]) + q_err) < 1e-3

    # ------------------------------------------------------------------ planning
    def _collides(self, arm_q: np.ndarray) -> bool:
        self.world.set_qpos_all(np.asarray(arm_q, dtype=np.float64))
        return bool(self.world.collide()) or bool(self._held_hits(arm_q))

    def cartesian(self, start_q: np.ndarray, pose: sapien.Pose) -> Trajectory | None:
        """A straight TCP line (and slerped rotation) to ``pose``, or None where that fails.

        Waypoints every ``pos_step`` m / ``rot_step`` rad are solved by mplib's pinocchio
        CLIK from the previous one, within the joint limits, and checked for collision and
        for jumps (a jump means the arm would have to flip its configuration). This replaces
        mplib's ``plan_screw``, which spends most of its time in toppra (about 0.14 s per call
        here) for a trajectory the simple profile of :func:`time_parameterize` serves as well.
        """
        start_q = np.asarray(start_q, dtype=np.float64)
        p0 = self.tcp_pose(start_q)
        dist = float(np.linalg.norm(pose.p - p0.p))
        dot = float(np.clip(abs(np.dot(p0.q, pose.q)), 0.0, 1.0))
        angle = 2.0 * np.arccos(dot)
        n = max(1, int(np.ceil(max(dist / self.pos_step, angle / self.rot_step))))
        rots = Slerp([0.0, 1.0], Rotation.from_quat([_xyzw(p0.q), _xyzw(pose.q)]))(np.linspace(0, 1, n + 1))
        base_inv = self.base_pose.inv()
        model, ee = self.planner.pinocchio_model, self.planner.move_group_link_id
        lo, hi = self._limits[:, 0].copy(), self._limits[:, 1].copy()
        lo[self.robot.arm_dof :] = hi[self.robot.arm_dof :] = self._fingers
        dof = self.robot.arm_dof
        q_full = self._full(start_q)
        path = [start_q]
        for k in range(1, n + 1):
            a = k / n
            goal = base_inv * sapien.Pose((1 - a) * p0.p + a * pose.p, _wxyz(rots[k].as_quat()))
            q_new, ok, _ = model.compute_IK_CLIK_JL(ee, np.hstack([goal.p, goal.q]), q_full, lo, hi, eps=1e-5, max_iter=100, dt=1.0)
            arm = np.asarray(q_new[:dof])
            if not ok or np.max(np.abs(arm - path[-1])) > self.max_joint_jump:
                self.last_blockers = set()
                self.last_line_failure = self._no_line_ik(arm, lo, hi) if not ok else "the arm would flip"
                return None
            if self._collides(arm):
                self.last_blockers = self.colliding_obstacles(arm) - {TABLE}
                self.last_line_failure = f"collides with {sorted(self.last_blockers) or 'the table or itself'}"
                return None
            path.append(arm)
            q_full = np.asarray(q_new)
        return Trajectory(self._timed(np.asarray(path)), "cartesian")

    def _no_line_ik(self, arm: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> str:
        """Why a waypoint had no IK: the joints the limited CLIK left at a limit, if any."""
        dof = self.robot.arm_dof
        at = np.flatnonzero((arm <= lo[:dof] + 1e-4) | (arm >= hi[:dof] - 1e-4))
        return f"no IK ({', '.join(self._joint_names[i] for i in at)} at a joint limit)" if len(at) else "no IK"

    def _timed(self, path: np.ndarray) -> np.ndarray:
        return time_parameterize(path, self.robot.joint_vel_limit, self.robot.joint_acc_limit, self.time_step)

    def rrt_to_qpos(self, start_q: np.ndarray, goals: Sequence[np.ndarray]) -> PlanResult:
        """RRTConnect (:func:`~nesy_maniskill.skills.rrt.rrt_connect`) in joint space to any of
        ``goals``, the held object checked with the arm at every configuration.

        Up to ``budget.tries`` tries, each with a larger sample budget and a stream of its
        own, before a ``planning_timeout``; a start that already collides fails at once,
        naming what it collides with.
        """
        start_q = np.asarray(start_q, dtype=np.float64)
        if self._collides(start_q):
            names = self.colliding_obstacles(start_q)
            return PlanResult(None, PLANNING_TIMEOUT, f"the start collides with {_named(names)}", frozenset(names - {TABLE}))
        dof = self.robot.arm_dof
        lo, hi = self._limits[:dof, 0], self._limits[:dof, 1]
        for samples in self.budget.per_try():
            res = rrt_connect(start_q, goals, lo, hi, lambda q: not self._collides(q), self._rng("rrt"), samples)
            if res.path is not None:
                return PlanResult(Trajectory(self._timed(res.path), "rrt"))
        spent = "+".join(map(str, self.budget.per_try()))
        return PlanResult(None, PLANNING_TIMEOUT, f"RRTConnect found no path to {len(goals)} IK goals in {spent} samples")

    def to_pose(self, start_q: np.ndarray, pose: sapien.Pose) -> PlanResult:
        """Plan to a TCP pose: a straight line first, RRTConnect to up to four of its IK
        solutions if that fails.

        Obstacles the robot already touches at ``start_q`` are left out for this motion (it
        must be able to move away from them). A failure names the obstacles in the way:
        those every IK solution collides with (``unreachable``), else those the straight
        line ran into (``planning_timeout``).
        """
        start_q = np.asarray(start_q, dtype=np.float64)
        with self.ignoring(sorted(self.colliding_obstacles(start_q))):
            traj = self.cartesian(start_q, pose)
            if traj is not None:
                return PlanResult(traj)
            line, line_blockers = self.last_line_failure, frozenset(self.last_blockers)
            sols = self.solve_ik(pose, start_q)
            if not sols.free:
                return PlanResult(None, UNREACHABLE, f"no collision-free IK for {pose}: {sols.why()}", sols.blockers)
            res = self.rrt_to_qpos(start_q, sols.free[:4])
            if res.ok:
                return res
            return replace(res, detail=f"{res.detail}; the straight line: {line}", blockers=res.blockers | line_blockers)


@dataclass(frozen=True)
class IKSolutions:
    """What one inverse-kinematics query found: the collision-free solutions (nearest the
    start first) and, for a failure's reason, how many solutions collided and with what
    (names, the table as ``TABLE``), and the joints that converged solutions needed beyond
    their limits."""

    free: tuple[np.ndarray, ...]
    colliding: int
    collides_with: frozenset[str]
    beyond_limits: tuple[str, ...]

    @property
    def blockers(self) -> frozenset[str]:
        """The obstacles (never the table) in the way of every solution, where all collided."""
        return self.collides_with - {TABLE} if not self.free else frozenset()

    def why(self) -> str:
        """Why no solution is free, in words."""
        if self.colliding:
            return f"all {self.colliding} IK solutions collide with {_named(self.collides_with)}"
        if self.beyond_limits:
            return f"the pose needs {', '.join(self.beyond_limits)} beyond the joint limits"
        return "no IK solution reaches the pose"


def _named(names: set[str] | frozenset[str]) -> str:
    """Obstacle names for a detail: the table by that name, nothing as the robot itself."""
    return ", ".join(sorted("the table" if n == TABLE else n for n in names)) or "the robot itself"


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.asarray([wxyz[1], wxyz[2], wxyz[3], wxyz[0]], dtype=np.float64)


def _wxyz(xyzw: np.ndarray) -> np.ndarray:
    return np.asarray([xyzw[3], xyzw[0], xyzw[1], xyzw[2]], dtype=np.float64)
