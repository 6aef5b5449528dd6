"""The 3D input of ``learned-rgbd``: depth points inside a *predicted* box, table and arm removed.

The privileged ``learned`` translator takes each object's 3D point from the median of its
ground-truth segment. A sensor-only network has no segment, only the boxes its own
queries predict, so its point is the median of the depth pixels inside the predicted box
that are neither the table nor the robot:

* **points**: the depth image back-projected to the world through the camera's
  calibration, subsampled to a fixed grid (:data:`GRID`, so the cost and the statistics do
  not depend on the camera resolution);
* **table**: the table top is the dominant horizontal plane seen by a calibrated camera,
  so its height is the mode of the points' world z (a 2 mm histogram, the 1-D form of a
  RANSAC plane fit for a plane whose normal is known from the calibration); points less
  than :data:`TABLE_MARGIN` above it, and everything below it (the floor), are dropped;
* **robot**: the arm's own surface points (``SensorFrame.robot.points``, from its forward
  kinematics) in a :class:`scipy.spatial.cKDTree`; pixels closer than the points'
  spacing plus :data:`ROBOT_MARGIN` to the arm are dropped.

:func:`foreground_grid` runs once per frame (when a scene is written to the data set and
on the robot alike) and :func:`box_stats` once per predicted box, in training and at
inference, so the network is trained on exactly the features it will get.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from nesy_maniskill.perception.geometry import backproject_pixels
from nesy_maniskill.tasks.capture import RobotBody

GRID = 112
"""Side of the point grid (pixels are subsampled to it by striding, nearest pixel)."""
TABLE_MARGIN = 0.008
"""Points less than this (m) above the table top count as table: more than the axial
noise of a depth sensor at our distances (a few mm)."""
ROBOT_MARGIN = 0.01
"""Added to the arm points' spacing (m): the sensor's noise around the arm's surface."""
MIN_BOX_POINTS = 3
"""A box with fewer foreground points than this has no 3D point (the query is dropped)."""
_BIN = 0.002  # histogram bin of the table height (m)


@dataclass(frozen=True, eq=False)
class ForegroundGrid:
    """World points on a ``GRID x GRID`` grid over the image, and which are foreground.

    ``points`` (G, G, 3) float32 (0 where there is no depth); ``mask`` (G, G) bool: valid
    depth, above the table, off the robot; ``colours`` (G, G, 3) uint8 the image there;
    ``table_z`` the estimated table height.
    """

    points: np.ndarray
    mask: np.ndarray
    colours: np.ndarray
    table_z: float


def grid_pixels(shape: tuple[int, int], grid: int = GRID) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices (grid,) of the image pixels the grid samples (cell centres)."""
    h, w = shape
    rows = ((np.arange(grid) + 0.5) * h / grid).astype(np.int64)
    cols = ((np.arange(grid) + 0.5) * w / grid).astype(np.int64)
    return rows, cols


def table_height(z: np.ndarray) -> float:
    """The mode of world heights ``z`` (m) on a 2 mm histogram: the table top's height."""
    z = np.asarray(z, dtype=np.float64)
    z = z[np.isfinite(z)]
    if z.size == 0:
        return 0.0
    edges = np.arange(np.floor(z.min() / _BIN) * _BIN, z.max() + 2 * _BIN, _BIN)
    counts, edges = np.histogram(z, bins=edges)
    k = int(np.argmax(counts))
    return float((edges[k] + edges[k + 1]) / 2)


def robot_mask(points: np.ndarray, robot: RobotBody, margin: float = ROBOT_MARGIN) -> np.ndarray:
    """(N,) True for ``points`` (N, 3) within ``spacing + margin`` of the arm's surface."""
    pts = np.asarray(points, dtype=np.float64)
    near = np.zeros(len(pts), dtype=bool)
    body = np.asarray(robot.points, dtype=np.float64)
    if len(pts) == 0 or len(body) == 0:
        return near
    radius = float(robot.spacing) + margin
    lo, hi = body.min(0) - radius, body.max(0) + radius
    cand = np.flatnonzero(((pts >= lo) & (pts <= hi)).all(1))  # only points near the arm's box
    if cand.size:
        dist, _ = cKDTree(body).query(pts[cand], k=1, distance_upper_bound=radius)
        near[cand] = np.isfinite(dist)
    return near


def foreground_grid(
    rgb: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    cam2world: np.ndarray,
    robot: RobotBody,
    grid: int = GRID,
) -> ForegroundGrid:
    """Back-project the grid's pixels and mark the foreground (see the module docstring)."""
    depth = np.asarray(depth, dtype=np.float64)
    rows, cols = grid_pixels(depth.shape, grid)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    d = depth[rr, cc]
    world = backproject_pixels(rr.reshape(-1), cc.reshape(-1), d.reshape(-1), intrinsics, cam2world)
    valid = (d > 0).reshape(-1) & np.isfinite(world).all(1)
    table_z = table_height(world[valid, 2])
    mask = valid & (world[:, 2] > table_z + TABLE_MARGIN)
    idx = np.flatnonzero(mask)
    mask[idx[robot_mask(world[idx], robot)]] = False
    world[~valid] = 0.0
    return ForegroundGrid(world.reshape(grid, grid, 3).astype(np.float32), mask.reshape(grid, grid),
                          np.asarray(rgb)[rr, cc], table_z)


NUM_DESCRIPTORS = 10
"""Per box: mean and std colour (6), top and median height above the table (2, dm), the
x and y spread of its points (2, dm): what the catalogue says an object looks like."""


@dataclass(frozen=True, eq=False)
class BoxStats:
    """Per box (Q): the median foreground point (NaN with too few), the point count, and
    the :data:`NUM_DESCRIPTORS` appearance and shape descriptors (0 with too few)."""

    points: np.ndarray  # (Q, 3)
    counts: np.ndarray  # (Q,)
    descriptors: np.ndarray  # (Q, D)


def box_stats(grid: ForegroundGrid, boxes: np.ndarray, min_points: int = MIN_BOX_POINTS) -> BoxStats:
    """The foreground cells inside each normalised (cx, cy, w, h) box (Q, 4), summarised.

    A grid cell belongs to a box when its centre lies inside it.
    """
    g = grid.mask.shape[0]
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = np.full((len(boxes), 3), np.nan)
    counts = np.zeros(len(boxes), dtype=np.int64)
    desc = np.zeros((len(boxes), NUM_DESCRIPTORS))
    for q, (cx, cy, w, h) in enumerate(boxes):
        c0 = int(np.clip(np.ceil((cx - w / 2) * g - 0.5), 0, g))
        c1 = int(np.clip(np.floor((cx + w / 2) * g - 0.5) + 1, 0, g))
        r0 = int(np.clip(np.ceil((cy - h / 2) * g - 0.5), 0, g))
        r1 = int(np.clip(np.floor((cy + h / 2) * g - 0.5) + 1, 0, g))
        if c1 <= c0 or r1 <= r0:
            continue
        inside = grid.mask[r0:r1, c0:c1]
        sel = grid.points[r0:r1, c0:c1][inside].astype(np.float64)
        counts[q] = len(sel)
        if len(sel) < min_points:
            continue
        out[q] = np.median(sel, axis=0)
        col = grid.colours[r0:r1, c0:c1][inside] / 255.0
        height = (sel[:, 2] - grid.table_z) * 10.0
        lo, hi = np.percentile(sel[:, :2], [10, 90], axis=0)
        desc[q] = [*col.mean(0), *col.std(0), np.percentile(height, 95), np.median(height),
                   *((hi - lo) * 10.0)]
    return BoxStats(out, counts, desc)


def box_points(grid: ForegroundGrid, boxes: np.ndarray, min_points: int = MIN_BOX_POINTS
               ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_stats`' median points (Q, 3) and counts (Q,)."""
    stats = box_stats(grid, boxes, min_points)
    return stats.points, stats.counts
