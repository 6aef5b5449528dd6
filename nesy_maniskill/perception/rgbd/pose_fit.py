"""A catalogue model fitted to one segment's depth points: upright pose and covariance.

Why a model fit: a box drawn around the visible points is biased towards the camera
(the far side is never seen) and takes its size from the outline, which stereo bleed
widens. The object's shape is known from the catalogue, so the pose is what places that
shape where the depth says its visible surface is, and the hidden lower parts come from
the model.

How (the choices measured on a prototype and on rgbd's own segments, issue 29):

* **Upright on its support**: objects rest upright, so the pose is (x, y, z, yaw).
  The first hypothesis rests on the measured support (the table or the object below):
  its height is held at ``support + height / 2``. Where the measured top disagrees (by
  more than ``height_agreement``: the support may be wrong, an unseen object below), a
  free-height start from the top is tried too, and wins only by ``support_margin``.
  Holding the height made stereo's bled and smoothed segments fit far better than
  letting the top face pull it. A segment taller than the model whose lowest point
  reaches down to its support is not tried free: it has taken in part of what stands on
  it (a tower's middle object bleeding into the one above), and the object rests where
  its own lower points are, not inside its neighbour.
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
  Where even the best fit sits partly in free space, the start was off (today's boxes
  lean several cm towards the camera on large objects): 8 more starts around it.
* **Covariance** over (x, y, z, yaw) from small_gicp's Hessian ``H`` of the final
  alignment (unit-weight Gauss-Newton, over a perturbation of the segment's points),
  carried to the pose's parameters and scaled by ``sigma^2`` (the larger of the
  residual rms and the sensor's depth noise), inflated for correlated pixels and for
  few points, with floors (model error; edges to a fraction of a pixel, which a plane
  fit does not see) and terms of the object's size times the shares of its outline
  hidden or cut off, of the model in free space and of the segment unexplained (a
  segment that is not all of one object). Where the height rests on the support, it
  carries the support's noise. A weak prior stands where the view says nothing: one
  flat face seen from above pins the height and leaves x, y (and yaw) to the prior.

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
from nesy_maniskill.symbolic.atoms import wrap_angle
from nesy_maniskill.tasks.objects import ObjectSpec

_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PoseFitConfig:
    """Settings of :func:`fit_pose` (metres, radians). The covariance terms were set on
    synthetic draws (tests) and on 20 scenes per sensor level (noisy, stereo, noisy at
    112 px, all with domain randomization) so that the 95 % region holds the truth
    90-98 % of the time."""

    # registration (small_gicp PLANE_ICP; its defaults are LiDAR-scale)
    downsampling: float = 0.004  # voxel of the segment's points
    max_points: int = 200  # more after downsampling: coarser voxels (a large face)
    min_points: int = 8  # fewer after downsampling: no fit
    model_spacing: float = 0.005  # model surface sampling
    max_correspondence: float = 0.025  # first round; shrinks by 0.7 a round ...
    min_correspondence: float = 0.01  # ... down to this
    rounds: int = 6  # rounds of ``iterations_per_round``, each reduced to upright
    iterations_per_round: int = 3
    normal_neighbours: int = 10
    converged_step: float = 2e-4  # m (+ 0.05 m per radian of yaw) between rounds
    camera_step: float = 0.2  # lattice of camera directions (rad) and log-ranges the facing sets are built for
    facing_change: float = 0.03  # share of changed facing points that rebuilds the target
    # starts and scoring
    height_agreement: float = 0.01  # support and top disagree by more: also a free-height start
    support_margin: float = 0.05  # score a free height needs over resting on the support
    inlier_distance: float = 0.008
    free_space_tolerance: float = 0.01  # + 3 depth sigmas: seen past a model point by more
    search_free: float = 0.1  # free-space share of the best fit that widens the search ...
    search_radius: float = 0.5  # ... to 8 starts this share of the short side around it,
    search_rounds: int = 2  # each refined this many rounds, the best ``search_keep`` ...
    search_keep: int = 2  # ... of them to the end
    # covariance
    correlation: float = 2.0  # neighbouring points are not independent: H counts them this much less
    full_points: int = 60  # fewer inliers: covariance scaled by full_points / inliers
    floor_std: float = 0.0005  # model and calibration error, every axis
    pixel_floor: float = 0.2  # pixels: x, y of edges the plane fit does not see
    occlusion_std: float = 0.05  # x shares of the outline hidden ...
    truncation_std: float = 0.2  # ... and cut by the border, of the model's long side
    free_space_std: float = 0.5  # x free-space share, of the long side
    outlier_std: float = 0.25  # x share of segment points not explained, of the long side
    support_std: float = 0.002  # height of a measured support (table plane, lower top)
    surface_offset: float = 1.0  # x depth sigma: the whole seen surface may sit off along the view ray
    prior_std_xy: float = 0.03  # where the view says nothing (one flat face) ...
    prior_std_z: float = 0.03  # ... the start's uncertainty stands
    shape_source: ShapeSource = "auto"

    def __post_init__(self) -> None:
        for name in ("downsampling", "max_correspondence", "min_correspondence", "inlier_distance",
                     "correlation", "prior_std_xy", "prior_std_z", "camera_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("rounds", "iterations_per_round", "min_points", "max_points", "full_points",
                     "search_rounds", "search_keep"):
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
        return _rigid_inverse(self.cam2world)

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


def _rigid_inverse(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (transpose and turn back; also far cheaper than
    a general inverse, which costs milliseconds under OpenMP's idle threads)."""
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def _pose(centre: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = centre
    return pose


def _upright(pose: np.ndarray, has_yaw: bool, rest_z: float | None) -> np.ndarray:
    """The pose with its rotation reduced to a turn about the world's up axis, and its
    height set to ``rest_z`` when it rests on a known support."""
    yaw = float(np.arctan2(pose[1, 0], pose[0, 0])) if has_yaw else 0.0
    centre = pose[:3, 3].copy()
    if rest_z is not None:
        centre[2] = rest_z
    return _pose(centre, yaw)


def _yaw_of(pose: np.ndarray) -> float:
    return float(np.arctan2(pose[1, 0], pose[0, 0]))


def _camera_cell(pose: np.ndarray, camera: np.ndarray, step: float) -> tuple[int, int, int]:
    """The camera's position in the model's frame on a spherical lattice (azimuth and
    elevation in ``step`` radians, log-range in ``step``): the facing set is computed
    from the lattice point, so nearby poses, and the many scenes that see an object from
    about the same direction and range, share one target."""
    x, y, z = pose[:3, :3].T @ (camera - pose[:3, 3])
    r = max(float(np.sqrt(x * x + y * y + z * z)), 1e-6)
    return (round(np.arctan2(y, x) / step), round(np.arcsin(np.clip(z / r, -1.0, 1.0)) / step),
            round(np.log(r) / step))


def _facing(model: ModelShape, cell: tuple[int, int, int], step: float) -> np.ndarray:
    """(M,) bool: the model points whose outward normal faces a camera at ``cell``."""
    az, el, r = (v * step for v in cell)
    cam_local = np.exp(r) * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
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


@lru_cache(maxsize=8192)
def _target(model: ModelShape, cell: tuple[int, int, int], step: float, neighbours: int) -> _Target:
    """The model's surface facing a camera at lattice point ``cell``, built once per
    model and cell (about 2 ms, the normals' estimate most of it: a fit mostly stays in
    one or two cells, and scenes repeat them)."""
    mask = _facing(model, cell, step)
    pts, nrm = model.points[mask], model.normals[mask]
    cloud = small_gicp.PointCloud(pts)
    tree = small_gicp.KdTree(cloud)
    small_gicp.estimate_normals(cloud, tree, neighbours)
    return _Target(mask, pts, nrm, cloud, tree, cKDTree(pts))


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
    resting: bool


def _refine(
    model: ModelShape, source: small_gicp.PointCloud, start: np.ndarray, camera: np.ndarray,
    rest_z: float | None, config: PoseFitConfig, rounds: range | None = None,
) -> _Candidate:
    """Upright point-to-plane ICP of the segment onto the model's camera-facing points,
    the facing part chosen again after each round (kept while it changes by less than
    ``facing_change`` of its points: building a target is the costly step); with
    ``rest_z``, the height stays there (the model rests on its support). ``rounds`` (of
    the correspondence schedule; all by default) lets a search refine many starts a
    little and carry on with the best."""
    has_yaw = model.yaw_period > 0
    pose, converged, h4 = start, False, np.zeros((4, 4))
    lattice, nb = config.camera_step, config.normal_neighbours
    cell = _camera_cell(pose, camera, lattice)
    target = _target(model, cell, lattice, nb)
    for k in range(config.rounds) if rounds is None else rounds:
        corr = max(config.min_correspondence, config.max_correspondence * 0.7**k)
        result = small_gicp.align(
            target.cloud, source, target.tree, init_T_target_source=_rigid_inverse(pose),
            registration_type="PLANE_ICP", max_correspondence_distance=corr,
            max_iterations=config.iterations_per_round,
        )
        new = _upright(_rigid_inverse(np.asarray(result.T_target_source)), has_yaw, rest_z)
        h4 = _to_pose_params(np.asarray(result.H), new[:3, 3])
        turn = abs(wrap_angle(_yaw_of(new) - _yaw_of(pose)))
        step = float(np.linalg.norm(new[:3, 3] - pose[:3, 3])) + 0.05 * turn
        pose = new
        moved = _camera_cell(pose, camera, lattice)
        if moved != cell:
            cell = moved
            changed = np.count_nonzero(_facing(model, cell, lattice) != target.mask)
            if changed > config.facing_change * len(target.points):
                target = _target(model, cell, lattice, nb)
                continue
        if step < config.converged_step and corr <= config.min_correspondence * 1.0001:
            converged = True
            break
    return _Candidate(pose, h4, converged, target, rest_z is not None)


@dataclass(frozen=True)
class _Scored:
    candidate: _Candidate
    score: float
    share: float
    rms: float
    free: float
    inliers: int


def _scored(cand: _Candidate, src: np.ndarray, view: DepthView, tol: float, config: PoseFitConfig) -> _Scored:
    """A refined candidate's inlier share, point-to-plane rms, free-space share and score."""
    rot, t = cand.pose[:3, :3], cand.pose[:3, 3]
    local = (src - t) @ rot  # the segment in the model's frame
    dist, nn = cand.target.kdtree.query(local)
    inl = dist < config.inlier_distance
    res = np.einsum("ij,ij->i", local[inl] - cand.target.points[nn[inl]], cand.target.normals[nn[inl]])
    rms = float(np.sqrt(np.mean(res**2))) if inl.any() else float("inf")
    free = _free_space_share(cand.target.points @ rot.T + t, view, tol)
    share = float(inl.mean())
    return _Scored(cand, share * (1.0 - free), share, rms, free, int(inl.sum()))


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
    low_z: float | None = None,
    depth_sigma: float,
    pixel_size: float,
    support_std: float | None = None,
    occluded: float = 0.0,
    truncated: float = 0.0,
    config: PoseFitConfig = PoseFitConfig(),
) -> PoseFit | None:
    """Fit ``model`` to one segment's world ``points`` (M, 3) (see the module doc).

    The start is today's box estimate: its footprint centre ``centre_xy`` and long-side
    ``yaw``, the world heights of the surface it stands on (``support_z``) and of its
    measured top (``top_z``) and, where known, of its lowest point (``low_z``).
    ``depth_sigma`` is the sensor's depth noise std at the
    segment's range and ``pixel_size`` a pixel's footprint there (m); ``support_std``
    the std of the support's measured height (``config.support_std`` when None);
    ``occluded`` and ``truncated`` the shares of its outline hidden by nearer things and
    cut by the image border. None with fewer than ``min_points`` points after
    downsampling."""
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
    # resting on the support (height held), and, where the measured top disagrees (the
    # support may be wrong: an unseen object below), free from the top
    starts: list[tuple[float, float | None]] = [(support_z + half_h, support_z + half_h)]
    # ... unless the segment is taller than the model and reaches down to the support:
    # then it took in part of what stands on it (see the module doc)
    overgrown = low_z is not None and (
        top_z - low_z > model.size[2] + config.height_agreement and low_z - support_z < half_h
    )
    if abs(top_z - half_h - starts[0][0]) > config.height_agreement and not overgrown:
        starts.append((top_z - half_h, None))
    if model.yaw_period > 0:
        along = yaw if model.size[0] >= model.size[1] else yaw - np.pi / 2
        yaws = [along, along + np.pi / 2]
    else:
        yaws = [0.0]
    tol = config.free_space_tolerance + 3 * depth_sigma
    best: _Scored | None = None
    best_start: tuple[float, float | None] | None = None

    for z, rest_z in starts:
        for y0 in yaws:
            start = _pose(np.array([centre_xy[0], centre_xy[1], z]), y0)
            cand = _scored(_refine(model, source, start, view.camera, rest_z, config), src, view, tol, config)
            # a free height must do clearly better than resting on the measured support
            margin = config.support_margin if best and best.candidate.resting and not cand.candidate.resting else 0.0
            if best is None or cand.score > best.score + margin:
                best, best_start = cand, (z, rest_z)
    if best is not None and best_start is not None and best.free > config.search_free:
        # the model sits partly where the sensor saw empty space: the start was off (a
        # box estimate's centre can be several cm towards the camera); try around it,
        # each start a few rounds, the most promising to the end
        z, rest_z = best_start
        r = config.search_radius * float(min(model.size[0], model.size[1]))
        coarse = range(min(config.search_rounds, config.rounds))
        tried = []
        for a in np.arange(8) * np.pi / 4:
            for y0 in yaws:
                start = _pose(np.array([centre_xy[0] + r * np.cos(a), centre_xy[1] + r * np.sin(a), z]), y0)
                tried.append(_scored(_refine(model, source, start, view.camera, rest_z, config, coarse), src, view, tol, config))
        tried.sort(key=lambda c: -c.score)
        for cand in tried[: config.search_keep]:
            done = _refine(model, source, cand.candidate.pose, view.camera, rest_z, config,
                           range(len(coarse), config.rounds))
            scored = _scored(done, src, view, tol, config)
            if scored.score > best.score:
                best = scored
    if best is None:
        return None
    cand, share, rms, free, n_in, score = best.candidate, best.share, best.rms, best.free, best.inliers, best.score
    s_std = config.support_std if support_std is None else support_std
    cov = _covariance(cand, model, n_in, share, rms, free, depth_sigma, pixel_size, s_std, occluded, truncated,
                      view.camera, config)
    fit_yaw = wrap_angle(_yaw_of(cand.pose), model.yaw_period)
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
    cand: _Candidate, model: ModelShape, n_inliers: int, share: float, rms: float, free: float,
    depth_sigma: float, pixel_size: float, support_std: float, occluded: float, truncated: float,
    camera: np.ndarray, config: PoseFitConfig,
) -> np.ndarray:
    """(4, 4) covariance over (x, y, z, yaw) (see the module doc)."""
    sigma2 = max(rms if np.isfinite(rms) else 0.0, depth_sigma, 1e-4) ** 2
    yaw_prior = model.yaw_period / np.sqrt(12.0) if model.yaw_period > 0 else np.pi
    prior = np.diag(1.0 / np.array([config.prior_std_xy, config.prior_std_xy, config.prior_std_z, yaw_prior]) ** 2)
    info = cand.h4 / (sigma2 * config.correlation) + prior
    info = 0.5 * (info + info.T)
    if cand.resting:
        # the height was held at the support's: (x, y, yaw) are known given it, and the
        # height as well as the support is (its measurement's noise, the table's or the
        # lower object's top)
        held = [0, 1, 3]
        cov = np.zeros((4, 4))
        cov[np.ix_(held, held)] = np.linalg.inv(info[np.ix_(held, held)])
        cov[2, 2] = support_std**2
    else:
        cov = np.linalg.inv(info)
    cov *= max(1.0, config.full_points / max(n_inliers, 1))
    reach = float(max(model.size[0], model.size[1]))
    # a hidden or cut-off outline, a model partly where the sensor saw empty space, or
    # segment points it does not explain (a segment that is not all of one object): the
    # fit may be off by that share of its size
    extra_xy = (
        (config.occlusion_std * occluded * reach) ** 2 + (config.truncation_std * truncated * reach) ** 2
        + (config.free_space_std * free * reach) ** 2 + (config.outlier_std * (1.0 - share) * reach) ** 2
    )
    floor_xy = config.floor_std**2 + (config.pixel_floor * pixel_size) ** 2  # edges: to a fraction of a pixel
    cov[:3, :3] += np.diag([floor_xy + extra_xy] * 2 + [config.floor_std**2])
    # the sensor's error is correlated over a surface (stereo's matching windows and
    # disparity steps, a depth camera's bias at a range): all the seen points may sit
    # off together along the view ray, which no number of points averages out; a height
    # held on the support keeps only the ray's horizontal part
    ray = cand.pose[:3, 3] - camera
    ray = ray / max(float(np.linalg.norm(ray)), 1e-9)
    if cand.resting:
        ray[2] = 0.0
    cov[:3, :3] += (config.surface_offset * depth_sigma) ** 2 * np.outer(ray, ray)
    if model.yaw_period == 0:
        cov[3, :], cov[:, 3] = 0.0, 0.0
        cov[3, 3] = np.pi**2 / 3  # uniform over a full turn: a cylinder has no yaw
    return 0.5 * (cov + cov.T)


def fit_segment(
    measure: SegmentMeasure, cloud: Cloud, frame: SensorFrame, spec: ObjectSpec,
    config: PoseFitConfig = PoseFitConfig(), support: tuple[float, float] | None = None,
) -> PoseFit | None:
    """:func:`fit_pose` of catalogue model ``spec`` to one of ``rgbd``'s segments,
    started from its measures (footprint, yaw, support and top above the table plane).
    ``support`` replaces the measured support by a (world height, std): the fitted top
    of the object it stands on, which the model knows better than the lower segment's
    outline (its top face may have taken in part of this one)."""
    ground = float(cloud.table_z(np.asarray(measure.centre_xy)))
    support_z, support_std = (ground + measure.support, None) if support is None else support
    return fit_pose(
        cloud.points[measure.rows, measure.cols],
        model_shape(spec, config.shape_source, config.model_spacing),
        DepthView.of(frame),
        centre_xy=np.asarray(measure.centre_xy),
        yaw=measure.yaw,
        support_z=support_z,
        support_std=support_std,
        top_z=ground + measure.top,
        low_z=ground + measure.low,
        # the per-pixel noise, or the table's spread at the segment's depth where larger
        depth_sigma=max(cloud.sigma_depth, float(np.median(cloud.spread[measure.rows, measure.cols]))),
        pixel_size=measure.px,
        occluded=measure.occluded,
        truncated=measure.truncated,
        config=config,
    )
