"""Pure geometry of the skills: grasps, placements, free table spots, pushes, viewpoints.

Everything here works on :class:`Box` values built from perception's
:class:`~nesy_maniskill.symbolic.atoms.ObjectEstimate` (never the simulator's state) and
returns numbers or poses, so the choices a skill makes can be tested without physics.

Frames: world frame, z up, table top at z = 0. Gripper orientations are top-down and
described by the *closing angle*: the world-xy angle of the TCP's y axis (the direction
the fingers close along). A closing angle and the same angle + pi are the same grasp with
the wrist turned half a turn, so both are offered and the one nearer the current wrist
angle is tried first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sapien

from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle
from nesy_maniskill.tasks.scenes import rect_corners

SQUARE_TOL = 0.01
"""Footprints whose sides differ by less than this (m) are treated as square (either axis)."""
SAME_SIDE = np.radians(10.0)
"""A viewpoint's corner this near the robot's direction is looked from alone (no second azimuth)."""


@dataclass(frozen=True)
class Box:
    """An upright box: centre (world), full size in its own yawed frame, yaw about z."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if min(self.size) <= 0:
            raise ValueError(f"box sizes must be positive, got {self.size}")

    @classmethod
    def from_estimate(cls, est: ObjectEstimate) -> Box:
        return cls(tuple(map(float, est.position)), tuple(map(float, est.size)), float(est.yaw))

    @property
    def top(self) -> float:
        return self.center[2] + self.size[2] / 2.0

    @property
    def bottom(self) -> float:
        return self.center[2] - self.size[2] / 2.0

    @property
    def xy(self) -> np.ndarray:
        return np.asarray(self.center[:2], dtype=np.float64)

    def corners(self, margin: float = 0.0) -> np.ndarray:
        """Footprint corners (4, 2), grown by ``margin`` on every side."""
        return rect_corners(*self.center[:2], self.size[0] + 2 * margin, self.size[1] + 2 * margin, self.yaw)

    def extent_along(self, direction: np.ndarray) -> float:
        """Half-width of the footprint along a horizontal unit vector (its support distance)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        d = np.asarray(direction, dtype=np.float64)[:2]
        return float(abs(d @ (c, s)) * self.size[0] / 2 + abs(d @ (-s, c)) * self.size[1] / 2)

    def moved(self, center: Sequence[float], yaw: float | None = None) -> Box:
        return Box(tuple(map(float, center)), self.size, self.yaw if yaw is None else float(yaw))


def top_down_quat(closing_angle: float) -> np.ndarray:
    """wxyz of a TCP pointing straight down whose fingers close along ``closing_angle``."""
    c, s = np.cos(closing_angle), np.sin(closing_angle)
    rot = np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])  # columns: x, y (closing), z (approach)
    return sapien.Pose(np.block([[rot, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])).q


def tilted_quat(closing_angle: float, tilt: float) -> np.ndarray:
    """wxyz of a top-down TCP turned by ``tilt`` about its closing axis.

    Turning about the closing axis keeps the finger pads parallel to the faces they
    squeeze, so a tilted grasp still holds flat; it lets the arm reach farther out.
    """
    c, s = np.cos(tilt / 2), np.sin(tilt / 2)
    return (sapien.Pose(q=top_down_quat(closing_angle)) * sapien.Pose(q=[c, 0.0, s, 0.0])).q


def closing_angle(pose: sapien.Pose) -> float:
    """The world-xy angle of a TCP pose's closing (y) axis."""
    y = pose.to_transformation_matrix()[:3, 1]
    return float(np.arctan2(y[1], y[0]))


def by_wrist_turn(angles: Sequence[float], current: float) -> list[float]:
    """``angles`` ordered by how little the wrist must turn from ``current`` (stable order)."""
    return sorted(angles, key=lambda a: abs(wrap_angle(a - current)))


def grasp_angles(box: Box, current: float, max_width: float) -> list[float]:
    """Closing angles across the object's shortest horizontal side, nearest wrist turn first.

    Square footprints (cylinders included: their estimated yaw is arbitrary) may be closed
    along either side. Sides wider than ``max_width`` are left out, so a too-wide object
    gives an empty list.
    """
    sx, sy = box.size[0], box.size[1]
    options = []
    if sx <= sy + SQUARE_TOL and sx <= max_width:
        options.append(box.yaw)
    if sy <= sx + SQUARE_TOL and sy <= max_width:
        options.append(box.yaw + np.pi / 2)
    return by_wrist_turn([wrap_angle(a + k * np.pi) for a in options for k in (0, 1)], current)


def grasp_tcp_height(box: Box, tip_below_tcp: float, depth: float, floor_clearance: float = 0.005) -> float:
    """TCP height for a top-down grasp.

    Tall objects are held ``depth`` below their top (where the finger pads are); flat ones
    at half their height. Either way the finger tips stay ``floor_clearance`` above what
    the object stands on.
    """
    want = box.top - min(depth, box.size[2] / 2.0)
    return max(want, box.bottom + tip_below_tcp + floor_clearance)


def place_yaws(held_size: Sequence[float], held_yaw: float, target: Box | None) -> list[float]:
    """Object yaws to put the held object down with, best first.

    On a target, the held object's long side is lined up with the target's long side so
    that a smaller object lies inside the target's footprint; square footprints allow all
    four quarter turns. On the table (``target`` None) the object keeps its yaw.
    """
    if target is None:
        return [held_yaw]
    h_square = abs(held_size[0] - held_size[1]) < SQUARE_TOL
    t_square = abs(target.size[0] - target.size[1]) < SQUARE_TOL
    base = target.yaw
    if h_square or t_square:
        options = [base + k * np.pi / 2 for k in range(4)]
    else:
        same = (held_size[0] >= held_size[1]) == (target.size[0] >= target.size[1])
        first = base if same else base + np.pi / 2
        options = [first, first + np.pi]
    return by_wrist_turn([wrap_angle(a) for a in options], held_yaw)


def place_offsets(held_size: Sequence[float], target: Box, share: float = 0.8) -> list[np.ndarray]:
    """Centres on ``target``'s top to put the held object at, best first.

    The centre first; then, on a target longer than the held object, shifted both ways
    along the target's long axis by ``share`` of the free length: a placement there keeps
    the object inside the target's footprint (so On still holds) while moving the hand
    away from a tall neighbour at one end.
    """
    xy = np.asarray(target.center[:2], dtype=np.float64)
    long_axis = 0 if target.size[0] >= target.size[1] else 1
    slack = share * (target.size[long_axis] - max(held_size[0], held_size[1])) / 2.0
    if slack < 0.01:
        return [xy]
    angle = target.yaw + (0.0 if long_axis == 0 else np.pi / 2)
    step = slack * np.array([np.cos(angle), np.sin(angle)])
    return [xy, xy + step, xy - step]


def free_table_spots(
    box: Box,
    others: Sequence[Box],
    region: tuple[tuple[float, float], tuple[float, float]],
    prefer: Sequence[float],
    clearances: Sequence[float] = (0.10, 0.06, 0.04, 0.025, 0.012),
    tall_extra: float = 0.05,
    step: float = 0.01,
) -> list[tuple[float, float]]:
    """Table positions (x, y) for ``box`` (at its own yaw) that overlap none of ``others``.

    Candidates lie on a ``step`` grid over ``region`` (bounds for the centre). The widest
    clearance that leaves any candidate wins; within it, spots nearest ``prefer`` come
    first. Objects taller than ``box`` are kept ``tall_extra`` farther away: the hand,
    wider than what it holds, must later come down beside them to grasp ``box`` again;
    on a crowded table that extra is dropped before giving up (a spot that may be hard
    to grasp from beats keeping the object in the hand). Empty when nothing fits even at
    the smallest clearance.
    """
    (x0, x1), (y0, y1) = region
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step), indexing="ij")
    cand = np.stack([xs.ravel(), ys.ravel()], axis=1)
    dist = np.hypot(cand[:, 0] - prefer[0], cand[:, 1] - prefer[1])
    tall = [o for o in others if o.top > box.size[2]]
    low = [o for o in others if o.top <= box.size[2]]
    tries = [(c, tall_extra) for c in clearances] + [(clearances[-1], 0.0)] if others else [(0.0, 0.0)]
    for clearance, extra in tries:
        free = ~footprints_overlap(cand, box.size[:2], box.yaw, low, clearance).any(axis=1)
        free &= ~footprints_overlap(cand, box.size[:2], box.yaw, tall, clearance + extra).any(axis=1)
        if free.any():
            idx = np.flatnonzero(free)
            idx = idx[np.argsort(dist[idx], kind="stable")]
            return [(float(cand[i, 0]), float(cand[i, 1])) for i in idx]
    return []


def footprints_overlap(
    centers: np.ndarray, size: Sequence[float], yaw: float, others: Sequence[Box], clearance: float = 0.0
) -> np.ndarray:
    """(K, M) bool: rectangles of ``size`` at ``yaw`` centred at ``centers`` (K, 2), grown by
    ``clearance``, overlap the footprints of ``others`` (separating-axis test)."""
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    if not others:
        return np.zeros((len(centers), 0), dtype=bool)

    def frame(a: float) -> np.ndarray:  # rows: the rectangle's x and y axes
        return np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])

    half_a = np.asarray(size[:2], dtype=np.float64) / 2 + clearance
    axes_a = frame(yaw)
    d_xy = np.stack([o.xy for o in others])  # (M, 2)
    half_b = np.stack([np.asarray(o.size[:2]) / 2 for o in others])  # (M, 2)
    axes_b = np.stack([frame(o.yaw) for o in others])  # (M, 2, 2)
    axes = np.concatenate([np.broadcast_to(axes_a, (len(others), 2, 2)), axes_b], axis=1)  # (M, 4, 2)
    r_a = np.abs(np.einsum("mnd,kd->mnk", axes, axes_a)) @ half_a  # (M, 4)
    r_b = np.einsum("mnk,mk->mn", np.abs(np.einsum("mnd,mkd->mnk", axes, axes_b)), half_b)  # (M, 4)
    delta = d_xy[None, :, :] - centers[:, None, :]  # (K, M, 2)
    proj = np.abs(np.einsum("kmd,mnd->kmn", delta, axes))  # (K, M, 4)
    return ~(proj > (r_a + r_b)[None]).any(axis=-1)


def unit2(v: Sequence[float]) -> np.ndarray:
    """A horizontal unit vector from the first two components of ``v``."""
    d = np.asarray(v, dtype=np.float64)[:2]
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        raise ValueError(f"direction {tuple(v)} has no horizontal component")
    return d / n


@dataclass(frozen=True)
class PushPath:
    """Where a push starts and ends (TCP xy), at which TCP height, with which wrist angle."""

    start: tuple[float, float]
    end: tuple[float, float]
    tcp_z: float
    closing_angles: tuple[float, ...]


def push_path(
    box: Box,
    direction: Sequence[float],
    distance: float,
    finger_half_thickness: float,
    tip_below_tcp: float,
    current_angle: float,
    gap: float = 0.02,
) -> PushPath:
    """A straight push that moves ``box`` by about ``distance`` along ``direction``.

    The closed fingers start ``gap`` before the object's near face, low on the object (so
    tall objects slide rather than tip) but with the tips clear of its support, and end
    ``distance`` past first contact. The fingers close across the push direction, so the
    two fingers side by side form the pushing face.
    """
    if distance <= 0:
        raise ValueError(f"push distance must be positive, got {distance}")
    d = unit2(direction)
    reach = box.extent_along(d) + finger_half_thickness + gap
    start = box.xy - d * reach
    end = start + d * (gap + distance)
    tcp_z = box.bottom + max(tip_below_tcp + 0.006, min(0.5 * box.size[2], 0.035))
    across = float(np.arctan2(d[1], d[0])) + np.pi / 2
    angles = by_wrist_turn([wrap_angle(across), wrap_angle(across + np.pi)], current_angle)
    return PushPath(tuple(start), tuple(end), float(tcp_z), tuple(angles))


def push_aside(
    camera_xy: Sequence[float],
    hidden: Box,
    obstacle: Box,
    region: tuple[tuple[float, float], tuple[float, float]],
    margin: float = 0.03,
    max_distance: float = 0.15,
) -> tuple[np.ndarray, float]:
    """Direction and distance that push ``obstacle`` sideways out of the camera's line to ``hidden``.

    The push is perpendicular to the camera-to-hidden ray in the table plane, to the side
    the obstacle already leans to, far enough that the two footprints no longer overlap
    across the ray (plus ``margin``). If that would leave the table ``region`` the other
    side is taken. The distance is capped at ``max_distance``.
    """
    ray = unit2(hidden.xy - np.asarray(camera_xy, dtype=np.float64)[:2])
    normal = np.array([-ray[1], ray[0]])
    offset = float(normal @ (obstacle.xy - hidden.xy))
    need = hidden.extent_along(normal) + obstacle.extent_along(normal) + margin
    (x0, x1), (y0, y1) = region
    sides = [1.0, -1.0] if offset >= 0 else [-1.0, 1.0]
    for sign in sides:
        dist = float(np.clip(need - sign * offset, 0.03, max_distance))
        end = obstacle.xy + sign * normal * dist
        if x0 <= end[0] <= x1 and y0 <= end[1] <= y1:
            return sign * normal, dist
    sign = sides[0]
    return sign * normal, float(np.clip(need - sign * offset, 0.03, max_distance))


def look_at_pose(eye: Sequence[float], target: Sequence[float], up_hint: Sequence[float]) -> sapien.Pose:
    """A camera pose in SAPIEN's convention (x forward, z up) at ``eye`` looking at ``target``.

    ``up_hint`` picks the roll about the viewing axis (it need not be orthogonal to it, only
    not parallel), so a straight-down view can still be rolled freely.
    """
    fwd = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    fwd /= np.linalg.norm(fwd)
    up = np.asarray(up_hint, dtype=np.float64)
    up = up - fwd * (up @ fwd)
    if np.linalg.norm(up) < 1e-6:
        raise ValueError("up_hint is parallel to the viewing direction")
    up /= np.linalg.norm(up)
    left = np.cross(up, fwd)
    mat = np.eye(4)
    mat[:3, :3] = np.stack([fwd, left, up], axis=1)
    mat[:3, 3] = eye
    return sapien.Pose(mat)


def half_view_angle(intrinsics: np.ndarray, width: int, height: int) -> float:
    """The narrowest half-angle of a pinhole camera's view (rad): from its optical axis to
    the nearest image edge, so a cone of it fits the image at every roll."""
    k = np.asarray(intrinsics, dtype=np.float64)
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    return float(min(np.arctan(cx / fx), np.arctan((width - cx) / fx), np.arctan(cy / fy), np.arctan((height - cy) / fy)))


def box_corners_3d(box: Box, margin: float = 0.0) -> np.ndarray:
    """The box's eight corners (8, 3), grown by ``margin`` on every side (up and down too)."""
    foot = box.corners(margin)
    return np.array([[x, y, z] for z in (box.bottom - margin, box.top + margin) for x, y in foot])


def view_distance(
    points: np.ndarray, target: Sequence[float], axis: Sequence[float], half_angle: float, nearest: float
) -> float:
    """How far from ``target`` along ``axis`` (a unit vector towards the camera) a camera
    looking at ``target`` must be so that every one of ``points`` (N, 3) lies within
    ``half_angle`` of its optical axis and none nearer than ``nearest`` along it.

    A point ``q`` (relative to ``target``) at depth ``r - q.axis`` and ``l`` off the axis
    is inside when ``l <= (r - q.axis) tan(half_angle)``: closed form, per point.
    """
    if not 0.0 < half_angle < np.pi / 2:
        raise ValueError(f"half_angle must lie in (0, pi/2), got {half_angle}")
    u = np.asarray(axis, dtype=np.float64)
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.asarray(target, dtype=np.float64)
    along = q @ u
    off = np.linalg.norm(q - along[:, None] * u, axis=1)
    return float(max(np.max(along + off / np.tan(half_angle)), np.max(along) + nearest))


@dataclass(frozen=True)
class Viewpoint:
    """A camera at ``eye`` looking at ``target`` (world), ``tilt`` (rad) off straight down."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    tilt: float


def corner_azimuth(box: Box, toward: Sequence[float]) -> np.ndarray:
    """The horizontal unit vector from the box's centre to its footprint corner nearest the
    direction ``toward``: looked at from there, the two side faces meeting at that corner
    show the same projected area (a face's width times the cosine between its normal and
    the view's horizontal direction: ``sy cos a = sx sin a`` where ``tan a = sy / sx``)."""
    d = unit2(toward)
    corners = box.corners() - box.xy
    dirs = corners / np.linalg.norm(corners, axis=1, keepdims=True)
    return dirs[int(np.argmax(dirs @ d))]


def viewpoints(
    box: Box,
    toward: Sequence[float],
    half_angle: float,
    nearest: float,
    tilts: Sequence[float],
    margin: float = 0.0,
    fill: float = 0.8,
    higher: float = 0.08,
) -> list[Viewpoint]:
    """Where a camera sees the whole of ``box`` (grown by ``margin``: its estimate's
    uncertainty), best first, each looking at the box's centre.

    Why oblique first: straight down, one flat top face pins the height and leaves x, y to
    the outline, and a large object fills a close view and is cut off by its edges. So
    for each of ``tilts`` (rad off vertical) the camera looks from the box's corner nearest
    ``toward`` (the robot's side, which the arm reaches), seeing the top and the two side
    faces meeting there, then straight from ``toward``; after them straight down, and
    straight down ``higher`` farther (fallbacks for when no other can be reached). Each is
    as near as :func:`view_distance` allows: every grown corner within ``fill`` of the
    half-angle's tangent, and none nearer than ``nearest`` along the view axis.
    """
    if not 0.0 < fill <= 1.0:
        raise ValueError(f"fill must lie in (0, 1], got {fill}")
    target = np.asarray(box.center, dtype=np.float64)
    points = box_corners_3d(box, margin)
    cone = float(np.arctan(fill * np.tan(half_angle)))
    toward_xy = unit2(toward)
    corner = corner_azimuth(box, toward_xy)
    sides = [corner] if float(corner @ toward_xy) > np.cos(SAME_SIDE) else [corner, toward_xy]
    out = []
    for tilt, side in [*((t, side) for t in tilts for side in sides), (0.0, toward_xy)]:
        axis = np.array([side[0] * np.sin(tilt), side[1] * np.sin(tilt), np.cos(tilt)])
        eye = target + view_distance(points, target, axis, cone, nearest) * axis
        out.append(Viewpoint(tuple(map(float, eye)), tuple(map(float, target)), float(tilt)))
    top = out[-1]
    out.append(Viewpoint((top.eye[0], top.eye[1], top.eye[2] + higher), top.target, 0.0))
    return out
