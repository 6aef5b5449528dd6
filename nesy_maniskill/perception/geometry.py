"""Camera geometry shared by the translators: back-projection, projection, footprints.

Pure numpy/OpenCV functions of arrays, so each can be checked on hand-made inputs.
Pixel ``(u, v)`` (column, row) covers ``[u, u + 1) x [v, v + 1)`` in the continuous
image coordinates of OpenCV intrinsics, so the ray of a pixel goes through its centre
``(u + 0.5, v + 0.5)``; rendered depth is the z-depth at that centre.
"""

from __future__ import annotations

import cv2
import numpy as np

from nesy_maniskill.symbolic.atoms import wrap_angle
from nesy_maniskill.tasks.scenes import rect_corners

#: Points in object-local box coordinates of the 8 corners of a unit box (+-0.5).
_UNIT_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)]
)


def backproject_pixels(
    rows: np.ndarray,
    cols: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    cam2world: np.ndarray,
) -> np.ndarray:
    """World points (M, 3) of pixels ``(rows, cols)`` with z-depths ``depth`` (M,)."""
    z = np.asarray(depth, dtype=np.float64)
    x = (np.asarray(cols) + 0.5 - intrinsics[0, 2]) / intrinsics[0, 0] * z
    y = (np.asarray(rows) + 0.5 - intrinsics[1, 2]) / intrinsics[1, 1] * z
    return np.stack([x, y, z], axis=-1) @ cam2world[:3, :3].T + cam2world[:3, 3]


def backproject(depth: np.ndarray, intrinsics: np.ndarray, cam2world: np.ndarray) -> np.ndarray:
    """World points (H, W, 3) of every pixel; NaN where depth is not positive."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    z = np.where(depth > 0, depth, np.nan)
    return backproject_pixels(v, u, z, intrinsics, cam2world)


def pixel_heights(depth: np.ndarray, intrinsics: np.ndarray, cam2world: np.ndarray) -> np.ndarray:
    """World height z (H, W) of every pixel's surface point; -inf where there is no depth."""
    h, w = depth.shape
    r = cam2world[2, :3]
    gu = r[0] * (np.arange(w) + 0.5 - intrinsics[0, 2]) / intrinsics[0, 0]
    gv = r[1] * (np.arange(h) + 0.5 - intrinsics[1, 2]) / intrinsics[1, 1]
    z = depth.astype(np.float64) * (gu[None, :] + gv[:, None] + r[2]) + cam2world[2, 3]
    return np.where(depth > 0, z, -np.inf)


def project(
    points: np.ndarray, intrinsics: np.ndarray, world2cam: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous image coordinates (M, 2) and z-depths (M,) of world points (M, 3)."""
    cam = np.asarray(points, dtype=np.float64) @ world2cam[:3, :3].T + world2cam[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack(
            [
                intrinsics[0, 0] * cam[:, 0] / z + intrinsics[0, 2],
                intrinsics[1, 1] * cam[:, 1] / z + intrinsics[1, 2],
            ],
            axis=-1,
        )
    return uv, z


def convex_silhouette(uv: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Pixels whose centres lie in the convex hull of ``uv``, and the hull's full area.

    The area counts the part outside the image as well (in pixels), which is how much of
    a silhouette the image border cuts off.
    """
    mask = np.zeros(shape, dtype=np.uint8)
    pts = np.asarray(uv, dtype=np.float64)
    if len(pts) < 3 or not np.all(np.isfinite(pts)):
        return mask.astype(bool), 0.0
    hull = cv2.convexHull(pts.astype(np.float32))[:, 0, :]
    area = float(cv2.contourArea(hull))
    # OpenCV treats integer coordinates as pixel centres; ours are at +0.5. 4-bit subpixels.
    fixed = np.rint((hull.astype(np.float64) - 0.5) * 16).astype(np.int32)
    big = 1 << 26  # keep far-away corners inside int32 after the shift
    cv2.fillConvexPoly(mask, np.clip(fixed, -big, big), 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool), area


def box_corners(centre: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    """World corners (8, 3) of a box of full extents ``size`` turned by ``yaw`` about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (_UNIT_CORNERS * np.asarray(size)) @ rot.T + np.asarray(centre)


def depth_noise_std(depth: np.ndarray, segmentation: np.ndarray, ids: np.ndarray) -> float:
    """Robust per-pixel depth noise (m) from second differences inside object segments.

    Along a row or column of a smooth surface, ``d[k-1] - 2 d[k] + d[k+1]`` is nearly 0
    (z-depth of a plane is close to linear across a few pixels), while independent
    noise of std s gives it std ``sqrt(6) s``; the median absolute value ignores
    creases between faces. Returns 0 when no three aligned pixels of one object exist.
    """
    inside = np.isin(segmentation, ids) & (depth > 0)
    diffs = []
    for d, seg, m in ((depth, segmentation, inside), (depth.T, segmentation.T, inside.T)):
        same = (seg[:, :-2] == seg[:, 1:-1]) & (seg[:, 1:-1] == seg[:, 2:])
        ok = same & m[:, :-2] & m[:, 1:-1] & m[:, 2:]
        diffs.append((d[:, :-2] - 2 * d[:, 1:-1] + d[:, 2:])[ok])
    r = np.abs(np.concatenate(diffs).astype(np.float64))
    if r.size == 0:
        return 0.0
    return float(1.4826 * np.median(r) / np.sqrt(6.0))


def oriented_footprint(
    xy: np.ndarray, lo_pct: float = 1.0, hi_pct: float = 99.0
) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre (2,), extents (2,) (long side first) and yaw of a top-down point set.

    The yaw is the minimum-area rectangle's (OpenCV), the extents and centre robust
    percentiles of the points along its axes. ``yaw`` lies in (-pi/2, pi/2] and points
    along the long side.
    """
    pts = np.asarray(xy, dtype=np.float64)
    if len(pts) >= 3:
        (_, _), (_, _), angle = cv2.minAreaRect(pts.astype(np.float32))
        yaw = float(np.deg2rad(angle))
    else:
        yaw = 0.0
    axes = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
    local = pts @ axes.T
    lo = np.percentile(local, lo_pct, axis=0)
    hi = np.percentile(local, hi_pct, axis=0)
    ext = hi - lo
    centre = ((lo + hi) / 2.0) @ axes
    if ext[1] > ext[0]:
        ext = ext[::-1]
        yaw += np.pi / 2
    yaw = wrap_angle(yaw, np.pi)
    if yaw <= -np.pi / 2 + 1e-12:
        yaw += np.pi
    return centre, ext, yaw


def rect_separation(centres: np.ndarray, extents: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """(N, N) signed separation of oriented rectangles by the separating-axis test.

    Positive: the largest gap along any of the two rectangles' edge normals (a lower
    bound on their distance, exact for parallel sides); negative: they overlap, by at
    least that much along every such axis. The diagonal is 0.
    """
    c = np.asarray(centres, dtype=np.float64)
    e = np.asarray(extents, dtype=np.float64)
    y = np.asarray(yaws, dtype=np.float64)
    n = len(c)
    corners = rect_corners(c[:, 0], c[:, 1], e[:, 0], e[:, 1], y)  # (N, 4, 2)
    axes = np.stack(
        [np.stack([np.cos(y), np.sin(y)], -1), np.stack([-np.sin(y), np.cos(y)], -1)], 1
    ).reshape(2 * n, 2)
    proj = np.einsum("icd,kd->ikc", corners, axes)  # (N, 2N, 4)
    mn, mx = proj.min(-1), proj.max(-1)
    gap = np.maximum(mn[None, :, :] - mx[:, None, :], mn[:, None, :] - mx[None, :, :])
    own = np.arange(2 * n).reshape(n, 2)
    pick = np.concatenate(
        [np.broadcast_to(own[:, None, :], (n, n, 2)), np.broadcast_to(own[None, :, :], (n, n, 2))],
        axis=-1,
    )  # (N, N, 4) axis indices of both rectangles
    sep = np.take_along_axis(gap, pick, axis=-1).max(-1)
    np.fill_diagonal(sep, 0.0)
    return sep


def aabb_of_rects(
    centres: np.ndarray, extents: np.ndarray, yaws: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """xy AABB corners (lo, hi), each (N, 2), of oriented rectangles."""
    c = np.asarray(centres, dtype=np.float64)
    e = np.asarray(extents, dtype=np.float64)
    y = np.asarray(yaws, dtype=np.float64)
    half = 0.5 * np.stack(
        [
            np.abs(np.cos(y)) * e[:, 0] + np.abs(np.sin(y)) * e[:, 1],
            np.abs(np.sin(y)) * e[:, 0] + np.abs(np.cos(y)) * e[:, 1],
        ],
        axis=-1,
    )
    return c - half, c + half
