"""A catalogue model fitted to one segment's depth points: upright pose and covariance.

Why a model fit: a box drawn around the visible points is biased towards the camera
(the far side is never seen) and takes its size from the outline, which stereo bleed
widens. The object's shape is known from the catalogue, so the pose is what places that
shape where the depth says its visible surface is, and the hidden lower parts come from
the model.

How (the choices measured on a prototype, issue 29):

* **Upright on its support**: objects rest upright, so the pose is (x, y, z, yaw).
  Height starts from the measured support (bottom on it) and from the measured top (top
  face where it is seen); the better-scoring fit is kept.
* **Coarse yaw from the box estimate**: the footprint's long side, matched to either
  horizontal model axis (two starts; a box is the same turned by pi, so two cover every
  case); a cylinder has no yaw.
* **Point-to-plane ICP** (small_gicp ``PLANE_ICP``), registering the *segment onto the
  model's camera-facing surface*: the full model onto a partial segment lets its back
  faces latch onto the visible front. After each few iterations the rotation is reduced
  to its yaw (roll and pitch dropped) and the camera-facing part is chosen again.
* **Score** = inlier share x (1 - free-space share): the share of segment points near
  the model, times one less the share of the model's visible points that would sit where
  the depth image sees *past* them (empty space in front of a farther surface). A
  product, so a fit that drifts off the object cannot buy inliers with free space.
* **Covariance** over (x, y, z, yaw) from small_gicp's Hessian ``H`` of the final
  alignment (unit-weight Gauss-Newton, over a perturbation of the segment's points),
  carried to the pose's parameters and scaled by ``sigma^2`` (the larger of the
  residual rms and the sensor's depth noise), inflated for correlated pixels, for few
  points and for a hidden or cut-off outline, with a weak prior where the view says
  nothing: one flat face seen from above pins z and leaves x, y (and yaw) to the prior.

Nothing here reads segmentation, poses or the env: points, the depth image with its
calibration, and the catalogue.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import small_gicp
from scipy.spatial import cKDTree

from nesy_maniskill.perception.geometry import project
from nesy_maniskill.perception.rgbd.cloud import Cloud
from nesy_maniskill.perception.rgbd.measures import SegmentMeasure
from nesy_maniskill.perception.rgbd.shapes import ModelShape, ShapeSource, model_shape
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.tasks.objects import ObjectSpec

_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PoseFitConfig:
    """Settings of :func:`fit_pose` (metres, radians)."""

    downsampling: float = 0.004
    max_correspondence: float = 0.025
    min_correspondence: float = 0.01
    rounds: int = 8
    iterations_per_round: int = 3
    normal_neighbours: int = 10
    facing_change: float = 0.02
    converged_step: float = 2e-4
    inlier_distance: float = 0.008
    free_space_tolerance: float = 0.01
    min_points: int = 8
    max_points: int = 400
    correlation: float = 2.0
    full_points: int = 60
    floor_std: float = 0.0005
    pixel_floor: float = 0.35
    occlusion_std: float = 0.05
    truncation_std: float = 0.2
    prior_std_xy: float = 0.03
    prior_std_z: float = 0.03
    shape_source: ShapeSource = "auto"

    def __post_init__(self) -> None:
        for name in ("downsampling", "max_correspondence", "min_correspondence", "inlier_distance",
                     "correlation", "prior_std_xy", "prior_std_z"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("rounds", "iterations_per_round", "min_points", "max_points", "full_points"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if self.min_correspondence > self.max_correspondence:
            raise ValueError("need min_correspondence <= max_correspondence")


@dataclass(frozen=True, eq=False)
class DepthView:
    """The depth image a fit is checked against for free space, with its calibration."""

    depth: np.ndarray  # (H, W) z-depth, 0 where none
    intrinsics: np.ndarray  # (3, 3)
    cam2world: np.ndarray  # (4, 4) OpenCV camera -> world

    @classmethod
    def of(cls, frame: SensorFrame) -> DepthView:
        return cls(frame.depth, frame.intrinsics, frame.cam2world)

    @property
    def world2cam(self) -> np.ndarray:
        return np.linalg.inv(self.cam2world)

    @property
    def camera(self) -> np.ndarray:
        """The camera centre in the world."""
        return self.cam2world[:3, 3]


@dataclass(frozen=True, eq=False)
class PoseFit:
    """One model's fitted upright pose.

    ``position`` is the model's box centre (world), ``yaw`` its turn about the world's
    up axis modulo the shape's symmetry (in [-pi/2, pi/2) for a box; 0 for a cylinder,
    which has none), ``size`` the catalogue's full extents. ``covariance`` (4, 4) is over
    (x, y, z, yaw); a cylinder's yaw row is uninformative (variance pi^2 / 3, no
    correlation). ``inlier_share`` and ``residual_rms`` are over the (downsampled)
    segment points, ``free_space_share`` over the model's camera-facing points in the
    image; ``score`` is what picked this fit among the starts."""

    model_id: str
    position: tuple[float, float, float]
    yaw: float
    size: tuple[float, float, float]
    covariance: np.ndarray
    n_points: int
    inliers: int
    inlier_share: float
    residual_rms: float
    free_space_share: float
    score: float
    converged: bool

    @property
    def position_covariance(self) -> np.ndarray:
        return self.covariance[:3, :3]


def yaw_difference(a: float, b: float, period: float) -> float:
    """Signed ``a - b`` modulo ``period`` (in [-period/2, period/2)); 0 for ``period`` 0
    (a shape without yaw)."""
    if period <= 0:
        return 0.0
    return float((a - b + period / 2) % period - period / 2)


def _pose(centre: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = centre
    return pose


def _upright(pose: np.ndarray, has_yaw: bool) -> np.ndarray:
    """The pose with its rotation reduced to a turn about the world's up axis."""
    yaw = float(np.arctan2(pose[1, 0], pose[0, 0])) if has_yaw else 0.0
    return _pose(pose[:3, 3], yaw)


def _yaw_of(pose: np.ndarray) -> float:
    return float(np.arctan2(pose[1, 0], pose[0, 0]))


def _facing(model: ModelShape, pose: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """(M,) bool: the model points whose outward normal faces the camera at ``pose``."""
    cam_local = pose[:3, :3].T @ (camera - pose[:3, 3])
    return np.einsum("ij,ij->i", model.normals, cam_local - model.points) > 0


@dataclass(frozen=True, eq=False)
class _Target:
    """The model points facing the camera, ready for small_gicp (normals estimated, tree
    built) and for scoring (a scipy tree, the exact normals)."""

    mask: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    cloud: small_gicp.PointCloud
    tree: small_gicp.KdTree
    kdtree: cKDTree


@lru_cache(maxsize=512)
def _cached_target(model: ModelShape, packed: bytes, neighbours: int) -> _Target:
    mask = np.unpackbits(np.frombuffer(packed, dtype=np.uint8), count=len(model.points)).astype(bool)
    pts, nrm = model.points[mask], model.normals[mask]
    cloud = small_gicp.PointCloud(pts)
    tree = small_gicp.KdTree(cloud)
    small_gicp.estimate_normals(cloud, tree, neighbours)
    return _Target(mask, pts, nrm, cloud, tree, cKDTree(pts))


def _target(model: ModelShape, mask: np.ndarray, neighbours: int) -> _Target:
    """The target of one facing set, built once per model and set (a few ms each: a
    box has few distinct sets, and scenes repeat them)."""
    return _cached_target(model, np.packbits(mask).tobytes(), neighbours)


def _to_pose_params(h6: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """small_gicp's Hessian over (rotation, translation) of a perturbation of the source
    (segment) points in the world, carried to the model's (x, y, z, yaw): moving the
    model by (dc, dyaw) about its centre is moving the points by the opposite turn about
    the centre, i.e. rotation ``-z dyaw`` and translation ``-dc + (z x c) dyaw``."""
    a = np.zeros((6, 4))
    a[2, 3] = -1.0
    a[3:, :3] = -np.eye(3)
    a[3:, 3] = np.cross(_Z, centre)
    return a.T @ h6 @ a


@dataclass(frozen=True)
class _Candidate:
    pose: np.ndarray
    h4: np.ndarray
    converged: bool
    target: _Target


def _refine(
    model: ModelShape, source: small_gicp.PointCloud, start: np.ndarray, camera: np.ndarray,
    config: PoseFitConfig,
) -> _Candidate:
    """Upright point-to-plane ICP of the segment onto the model's camera-facing points.
    The facing set is chosen again after each round, kept while it changes by less than
    ``facing_change`` of its points (a can's curved side changes a little every round)."""
    has_yaw = model.yaw_period > 0
    pose, converged, h4 = start, False, np.zeros((4, 4))
    target = _target(model, _facing(model, pose, camera), config.normal_neighbours)
    for k in range(config.rounds):
        corr = max(config.min_correspondence, config.max_correspondence * 0.7**k)
        result = small_gicp.align(
            target.cloud, source, target.tree, init_T_target_source=np.linalg.inv(pose),
            registration_type="PLANE_ICP", max_correspondence_distance=corr,
            max_iterations=config.iterations_per_round,
        )
        new = _upright(np.linalg.inv(result.T_target_source), has_yaw)
        h4 = _to_pose_params(np.asarray(result.H), new[:3, 3])
        turn = abs(yaw_difference(_yaw_of(new), _yaw_of(pose), 2 * np.pi))
        step = float(np.linalg.norm(new[:3, 3] - pose[:3, 3])) + 0.05 * turn
        pose = new
        mask = _facing(model, pose, camera)
        if np.count_nonzero(mask != target.mask) > config.facing_change * max(len(target.points), 1):
            target = _target(model, mask, config.normal_neighbours)
        elif step < config.converged_step and corr <= config.min_correspondence * 1.0001:
            converged = True
            break
    return _Candidate(pose, h4, converged, target)


def _free_space_share(world_pts: np.ndarray, view: DepthView, tolerance: float) -> float:
    """Share of ``world_pts`` in the image whose pixel's measured depth lies beyond them
    by more than ``tolerance``: the sensor saw through where the model would be."""
    uv, z = project(world_pts, view.intrinsics, view.world2cam)
    h, w = view.depth.shape
    with np.errstate(invalid="ignore"):
        cols, rows = np.floor(uv[:, 0]), np.floor(uv[:, 1])
        inside = (z > 0) & (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    if not inside.any():
        return 0.0
    seen = view.depth[rows[inside].astype(int), cols[inside].astype(int)]
    valid = seen > 0
    if not valid.any():
        return 0.0
    return float(np.mean(seen[valid] > z[inside][valid] + tolerance))


def fit_pose(
    points: np.ndarray,
    model: ModelShape,
    view: DepthView,
    *,
    centre_xy: np.ndarray,
    yaw: float,
    support_z: float,
    top_z: float,
    depth_sigma: float,
    pixel_size: float,
    occluded: float = 0.0,
    truncated: float = 0.0,
    config: PoseFitConfig = PoseFitConfig(),
) -> PoseFit | None:
    """Fit ``model`` to one segment's world ``points`` (M, 3) (see the module doc).

    The start is today's box estimate: its footprint centre ``centre_xy`` and long-side
    ``yaw``, the world heights of the surface it stands on (``support_z``) and of its
    measured top (``top_z``). ``depth_sigma`` is the sensor's depth noise std at the
    segment's range and ``pixel_size`` a pixel's footprint there (m); ``occluded`` and ``truncated`` the shares of its outline hidden by
    nearer things and cut by the image border. None with fewer than ``min_points``
    points after downsampling."""
    pts = np.asarray(points, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < config.min_points:
        return None
    source = small_gicp.voxelgrid_sampling(small_gicp.PointCloud(pts), config.downsampling)
    if source.size() > config.max_points:  # a large face: coarser voxels, as informative and faster
        coarser = config.downsampling * np.sqrt(source.size() / config.max_points)
        source = small_gicp.voxelgrid_sampling(small_gicp.PointCloud(pts), coarser)
    src = np.asarray(source.points())[:, :3]
    if len(src) < config.min_points:
        return None
    half_h = model.size[2] / 2
    heights = [support_z + half_h]
    if abs(top_z - half_h - heights[0]) > 0.005:
        heights.append(top_z - half_h)
    if model.yaw_period > 0:
        along = yaw if model.size[0] >= model.size[1] else yaw - np.pi / 2
        yaws = [along, along + np.pi / 2]
    else:
        yaws = [0.0]
    tol = config.free_space_tolerance + 3 * depth_sigma
    best: tuple[float, _Candidate, float, float, float, int] | None = None
    for z in heights:
        for y0 in yaws:
            start = _pose(np.array([centre_xy[0], centre_xy[1], z]), y0)
            cand = _refine(model, source, start, view.camera, config)
            rot, t = cand.pose[:3, :3], cand.pose[:3, 3]
            local = (src - t) @ rot  # the segment in the model's frame
            dist, nn = cand.target.kdtree.query(local)
            inl = dist < config.inlier_distance
            res = np.einsum("ij,ij->i", local[inl] - cand.target.points[nn[inl]], cand.target.normals[nn[inl]])
            facing_w = cand.target.points @ rot.T + t
            rms = float(np.sqrt(np.mean(res**2))) if inl.any() else float("inf")
            free = _free_space_share(facing_w, view, tol)
            share = float(inl.mean())
            score = share * (1.0 - free)
            if best is None or score > best[0]:
                best = (score, cand, share, rms, free, int(inl.sum()))
    if best is None:
        return None
    score, cand, share, rms, free, n_in = best
    cov = _covariance(cand, model, n_in, rms, depth_sigma, pixel_size, occluded, truncated, config)
    fit_yaw = yaw_difference(_yaw_of(cand.pose), 0.0, model.yaw_period)
    cov.setflags(write=False)
    return PoseFit(
        model_id=model.model_id,
        position=tuple(float(v) for v in cand.pose[:3, 3]),
        yaw=fit_yaw,
        size=tuple(float(v) for v in model.size),
        covariance=cov,
        n_points=len(src),
        inliers=n_in,
        inlier_share=share,
        residual_rms=rms,
        free_space_share=free,
        score=score,
        converged=cand.converged,
    )


def _covariance(
    cand: _Candidate, model: ModelShape, n_inliers: int, rms: float, depth_sigma: float,
    pixel_size: float, occluded: float, truncated: float, config: PoseFitConfig,
) -> np.ndarray:
    """(4, 4) covariance over (x, y, z, yaw) (see the module doc)."""
    sigma2 = max(rms if np.isfinite(rms) else 0.0, depth_sigma, 1e-4) ** 2
    yaw_prior = model.yaw_period / np.sqrt(12.0) if model.yaw_period > 0 else np.pi
    prior = np.diag(1.0 / np.array([config.prior_std_xy, config.prior_std_xy, config.prior_std_z, yaw_prior]) ** 2)
    info = cand.h4 / (sigma2 * config.correlation) + prior
    cov = np.linalg.inv(0.5 * (info + info.T))
    cov *= max(1.0, config.full_points / max(n_inliers, 1))
    reach = float(max(model.size[0], model.size[1]))
    extra_xy = (config.occlusion_std * occluded * reach) ** 2 + (config.truncation_std * truncated * reach) ** 2
    floor_xy = config.floor_std**2 + (config.pixel_floor * pixel_size) ** 2  # edges: to a fraction of a pixel
    cov[:3, :3] += np.diag([floor_xy + extra_xy] * 2 + [config.floor_std**2])
    if model.yaw_period == 0:
        cov[3, :], cov[:, 3] = 0.0, 0.0
        cov[3, 3] = np.pi**2 / 3  # uniform over a full turn: a cylinder has no yaw
    return 0.5 * (cov + cov.T)


def fit_segment(
    measure: SegmentMeasure, cloud: Cloud, frame: SensorFrame, spec: ObjectSpec,
    config: PoseFitConfig = PoseFitConfig(),
) -> PoseFit | None:
    """:func:`fit_pose` of catalogue model ``spec`` to one of ``rgbd``'s segments,
    started from its measures (footprint, yaw, support and top above the table plane)."""
    ground = float(cloud.table_z(np.asarray(measure.centre_xy)))
    return fit_pose(
        cloud.points[measure.rows, measure.cols],
        model_shape(spec, config.shape_source),
        DepthView.of(frame),
        centre_xy=np.asarray(measure.centre_xy),
        yaw=measure.yaw,
        support_z=ground + measure.support,
        top_z=ground + measure.top,
        depth_sigma=cloud.sigma_depth,
        pixel_size=measure.px,
        occluded=measure.occluded,
        truncated=measure.truncated,
        config=config,
    )
