"""From a depth image to the points that may belong to objects.

The table is found, not assumed: a RANSAC plane fit (Fischler & Bolles, 1981) over a
subsample of the back-projected pixels, restricted to planes within ``max_tilt`` of the
world's up axis (the camera calibration says where up is), refined by least squares on
its inliers. Heights are measured from that plane. A pixel is a candidate object point
when it lies above the plane by a margin that grows with the measured depth noise (at
its depth: the table's own height spread, depth bin by depth bin), and
is farther than ``robot_radius`` from the robot's own surface points (posed by its
forward kinematics, what a real robot knows of itself), and is no flying pixel (fewer
than ``min_neighbours`` of its 8 neighbours at a similar depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from nesy_maniskill.perception.geometry import backproject, depth_noise_std
from nesy_maniskill.perception.sensing import SensorFrame


@dataclass(frozen=True)
class CloudConfig:
    """RANSAC and masking settings (metres, radians)."""

    ransac_samples: int = 3000
    ransac_iterations: int = 120
    inlier_tol: float = 0.006
    max_tilt: float = 0.35
    base_margin: float = 0.005
    noise_margin: float = 3.0
    max_height: float = 0.6
    robot_radius_spacings: float = 2.0
    min_neighbours: int = 3

    def __post_init__(self) -> None:
        for name in ("ransac_samples", "ransac_iterations"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 3:
                raise ValueError(f"{name} must be an integer >= 3, got {getattr(self, name)!r}")
        for name in ("inlier_tol", "max_tilt", "max_height", "robot_radius_spacings"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.base_margin < 0 or self.noise_margin < 0:
            raise ValueError("base_margin and noise_margin must be >= 0")


@dataclass(frozen=True, eq=False)
class Cloud:
    """One frame's pixels in the world: ``points`` (H, W, 3) world points (NaN without
    depth), ``height`` (H, W) above the table plane (NaN without depth), ``candidate``
    (H, W) pixels that may belong to an object, ``sigma_depth`` the measured per-pixel
    depth noise, ``spread`` (H, W) the table's robust height spread at each pixel's depth
    (stereo's disparity steps, which the per-pixel noise misses), ``margin`` (H, W) the
    height above the plane from which each pixel is a candidate,
    ``plane`` (normal (3,), offset) with ``height = normal . p + offset``."""

    points: np.ndarray
    height: np.ndarray
    candidate: np.ndarray
    sigma_depth: float
    spread: np.ndarray
    margin: np.ndarray
    normal: np.ndarray
    offset: float

    def table_z(self, xy: np.ndarray) -> np.ndarray:
        """World z of the table plane under horizontal positions ``xy`` (..., 2)."""
        n = self.normal
        return -(self.offset + xy[..., 0] * n[0] + xy[..., 1] * n[1]) / n[2]


class NoTableInView(ValueError):
    """The depth image holds no near-horizontal plane to read the scene against."""


def fit_table_plane(
    points: np.ndarray, config: CloudConfig, rng: np.random.Generator
) -> tuple[np.ndarray, float]:
    """Unit upward normal and offset of the dominant near-horizontal plane in ``points``
    (M, 3) (at most ``config.ransac_samples`` of them are used)."""
    if len(points) < 3:
        raise NoTableInView(f"need at least 3 depth points to find the table, got {len(points)}")
    sample = points[rng.choice(len(points), min(len(points), config.ransac_samples), replace=False)]
    tri = sample[rng.integers(0, len(sample), size=(config.ransac_iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals = normals[ok] / norm[ok, None]
    normals *= np.sign(normals[:, 2:3] + 1e-12)
    upright = normals[:, 2] >= np.cos(config.max_tilt)
    if not upright.any():
        raise NoTableInView("no near-horizontal plane in the depth image: is the table in view?")
    normals, anchors = normals[upright], tri[ok][upright, 0]
    offsets = -np.einsum("kd,kd->k", normals, anchors)
    dist = np.abs(sample @ normals.T + offsets)  # (samples, hypotheses)
    best = int(np.argmax((dist < config.inlier_tol).sum(axis=0)))
    # least-squares refinement: the plane through the inliers' centroid along their
    # direction of least variance
    pts = sample[dist[:, best] < config.inlier_tol]
    centroid = pts.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((pts - centroid).T))
    normal = vecs[:, 0] * np.sign(vecs[2, 0])
    return normal, float(-normal @ centroid)


def _supported(depth: np.ndarray, mask: np.ndarray, tol: float, need: int) -> np.ndarray:
    """``mask`` less the pixels with fewer than ``need`` of their 8 neighbours within
    ``tol`` in depth: drops the "flying pixels" a depth sensor leaves between a
    foreground edge and the background, which belong to neither surface."""
    h, w = depth.shape
    d = np.pad(np.where(depth > 0, depth, np.nan), 1, constant_values=np.nan)
    rows, cols = np.nonzero(mask)
    here = depth[rows, cols]
    count = np.zeros(len(rows), dtype=np.int8)
    with np.errstate(invalid="ignore"):
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr or dc:
                    count += np.abs(d[rows + 1 + dr, cols + 1 + dc] - here) < tol
    out = np.zeros((h, w), dtype=bool)
    out[rows, cols] = count >= need
    return out


def _table_spread(depth: np.ndarray, height: np.ndarray, valid: np.ndarray, bins: int = 8) -> np.ndarray:
    """(H, W) robust std of the table's heights at each pixel's depth.

    Depth error grows with distance (quadratically for stereo and structured light:
    disparity steps), and second differences miss the steps of a piecewise-flat
    stereo surface. So the spread (1.4826 MAD) of the heights of points near the plane
    is measured in depth bins and interpolated; objects there are few and MAD ignores them."""
    with np.errstate(invalid="ignore"):
        near = valid & (np.abs(height) < 0.03)
    if near.sum() < 10 * bins:
        return np.zeros(depth.shape)
    d, h = depth[near], height[near]
    edges = np.quantile(d, np.linspace(0.0, 1.0, bins + 1))
    which = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, bins - 1)
    centres, spread = [], []
    for b in range(bins):
        hb = h[which == b]
        if len(hb) >= 10:
            centres.append(float(np.median(d[which == b])))
            spread.append(1.4826 * float(np.median(np.abs(hb - np.median(hb)))))
    return np.interp(depth, centres, spread)


def build_cloud(frame: SensorFrame, config: CloudConfig = CloudConfig()) -> Cloud:
    """The frame's points, table plane, and candidate object pixels (see module doc)."""
    depth = frame.depth
    valid = np.isfinite(depth) & (depth > 0)
    points = backproject(np.where(valid, depth, np.nan), frame.intrinsics, frame.cam2world)
    rows, cols = np.nonzero(valid)
    rng = np.random.default_rng(0)  # the same frame always gives the same plane
    pick = rng.choice(len(rows), min(len(rows), config.ransac_samples), replace=False)
    normal, offset = fit_table_plane(points[rows[pick], cols[pick]], config, rng)
    height = points @ normal + offset  # NaN without depth
    table = (np.abs(np.nan_to_num(height, nan=np.inf)) < config.inlier_tol).astype(np.int32)
    sigma = depth_noise_std(depth, table, np.array([1]))
    spread = _table_spread(depth, height, valid)
    margin = config.base_margin + config.noise_margin * np.maximum(sigma, spread)
    if frame.catalogue:  # never so high that the lowest object could not show above it
        margin = np.minimum(margin, 0.5 * min(spec.size[2] for spec in frame.catalogue))
    with np.errstate(invalid="ignore"):
        candidate = valid & (height > margin) & (height < config.max_height)
    candidate = _supported(depth, candidate, max(config.base_margin, config.noise_margin * sigma), config.min_neighbours)
    radius = config.robot_radius_spacings * frame.robot.spacing
    robot = frame.robot.points
    if candidate.any() and len(robot):
        near = points[candidate]
        lo, hi = near.min(axis=0) - radius, near.max(axis=0) + radius
        robot = robot[np.all((robot >= lo) & (robot <= hi), axis=1)]
    if candidate.any() and len(robot):
        d, _ = cKDTree(robot).query(points[candidate], k=1, distance_upper_bound=radius)
        keep = candidate.copy()
        keep[candidate] = ~np.isfinite(d)
        candidate = keep
    return Cloud(points, height, candidate, float(sigma), spread, margin, normal, offset)
