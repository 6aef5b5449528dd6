"""Object segments from candidate pixels: components, then splits by level and colour.

1. **Components**: 4-neighbour pixels join when their world points are closer than
   ``join_dist + join_pixels * pixel footprint`` (a depth jump separates an occluder
   from what is behind it); components under ``min_pixels`` are dropped.
2. **Levels**: two touching objects come out as one component. Their tops are
   table-parallel surfaces (normals within ``up_cos`` of the plane normal) at distinct
   heights. A level is accepted when its height above a lower accepted level or the
   table matches an episode object's height (``height_tol``), the catalogue being what
   says which heights are objects. Each point goes to the lowest level at or above it
   whose top surface lies over it (objects are upright prisms), so a stack is cut
   between its layers and two side-by-side objects of different heights apart.
3. **Colour**: a segment whose footprint is larger than any episode object's, or whose
   height above its support matches no object's but does match a pair's, is split in
   two by k-means on colour (CIE Lab) and position (the split kept when both parts are
   large enough).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from nesy_maniskill.perception.geometry import oriented_footprint
from nesy_maniskill.perception.rgbd.cloud import Cloud
from nesy_maniskill.perception.rgbd.measures import lowest


@dataclass(frozen=True)
class SegmentConfig:
    """Segmentation settings (metres; counts in pixels)."""

    join_dist: float = 0.012
    join_pixels: float = 3.0
    min_pixels: int = 20
    up_cos: float = 0.9
    level_gap: float = 0.008
    min_level_points: int = 8
    height_tol: float = 0.012
    under_radius: float = 0.006
    footprint_margin: float = 0.03
    colour_weight: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.min_pixels, int) or self.min_pixels < 3:
            raise ValueError(f"min_pixels must be an integer >= 3, got {self.min_pixels!r}")
        for name in ("join_dist", "up_cos", "level_gap", "height_tol", "under_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


def _normals_up(cloud: Cloud, labels: np.ndarray) -> np.ndarray:
    """(H, W) |cos| of each pixel's surface normal with the table normal; 0 where its
    neighbours lie outside its own segment (computed at labelled pixels only)."""
    h, w = labels.shape
    up = np.zeros((h, w))
    rows, cols = np.nonzero(labels[1:-1, 1:-1])
    rows, cols = rows + 1, cols + 1
    lab = labels[rows, cols]
    same = (
        (labels[rows, cols + 1] == lab) & (labels[rows, cols - 1] == lab)
        & (labels[rows + 1, cols] == lab) & (labels[rows - 1, cols] == lab)
    )
    rows, cols = rows[same], cols[same]
    p = cloud.points
    n = np.cross(p[rows, cols + 1] - p[rows, cols - 1], p[rows + 1, cols] - p[rows - 1, cols])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.abs(n @ cloud.normal) / np.linalg.norm(n, axis=-1)
    up[rows, cols] = np.where(np.isfinite(c), c, 0.0)
    return up


def components(cloud: Cloud, fx: float, depth: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """(H, W) labels 1..K of connected candidate pixels (0: none), small ones dropped."""
    cand = cloud.candidate
    h, w = cand.shape
    labels = np.zeros((h, w), dtype=np.int32)
    n = int(cand.sum())
    if n == 0:
        return labels
    node = np.full((h, w), -1, dtype=np.int64)
    node[cand] = np.arange(n)
    rows, cols = np.nonzero(cand)
    ends_a, ends_b = [], []
    for dr, dc in ((0, 1), (1, 0)):
        inside = (rows + dr < h) & (cols + dc < w)
        r, c = rows[inside], cols[inside]
        nr, nc = r + dr, c + dc
        both = cand[nr, nc]
        r, c, nr, nc = r[both], c[both], nr[both], nc[both]
        gap = np.linalg.norm(cloud.points[r, c] - cloud.points[nr, nc], axis=-1)
        tol = config.join_dist + config.join_pixels * np.maximum(depth[r, c], depth[nr, nc]) / fx
        ok = gap < tol
        ends_a.append(node[r[ok], c[ok]])
        ends_b.append(node[nr[ok], nc[ok]])
    a, b = np.concatenate(ends_a), np.concatenate(ends_b)
    graph = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    ids, counts = np.unique(comp, return_counts=True)
    keep = ids[counts >= config.min_pixels]
    lut = np.zeros(comp.max() + 1, dtype=np.int32)
    lut[keep] = np.arange(1, len(keep) + 1)
    labels[rows, cols] = lut[comp]
    return labels


def _levels(
    tops: np.ndarray, heights: np.ndarray, footprints: np.ndarray, config: SegmentConfig
) -> list[tuple[float, float]]:
    """Accepted top-surface levels (ascending) among upward-facing points ``tops``
    (M, 3), each with the height it stands on: the lower accepted level or the table
    (0) above which it rises by the catalogue height it matches best.

    When the highest level matches no object from any base but a pair of objects does
    (a stack whose lower top is hidden under the upper object), the hidden level is
    added at the lower object's height; of the two orders, the one whose upper object's
    footprint is closer to the top surface's is taken."""
    if len(tops) == 0:
        return []
    order = np.argsort(tops[:, 2])
    z = tops[order, 2]
    cuts = np.flatnonzero(np.diff(z) > config.level_gap) + 1
    need = max(config.min_level_points, int(0.03 * len(z)))
    groups = [g for g in np.split(np.arange(len(z)), cuts) if len(g) >= need]
    accepted: list[tuple[float, float]] = []
    for g in groups:
        level = float(np.median(z[g]))
        bases = np.array([0.0, *(a for a, _ in accepted)])
        miss = np.min(np.abs(level - bases[:, None] - heights[None, :]), axis=1)
        if miss.min() < config.height_tol:
            accepted.append((level, float(bases[int(np.argmin(miss))])))
    if not groups:
        return accepted
    top = float(np.median(z[groups[-1]]))
    if accepted and accepted[-1][0] == top:
        return accepted
    base = accepted[-1][0] if accepted else 0.0
    pair = np.abs(top - base - heights[:, None] - heights[None, :])  # [lower, upper]
    np.fill_diagonal(pair, np.inf)
    if pair.min() >= config.height_tol:
        return accepted
    _, ext, _ = oriented_footprint(tops[order[groups[-1]], :2], 2.0, 98.0)
    fit = np.abs(footprints - ext[None, :]).sum(axis=1)  # upper footprint vs top surface
    score = np.where(pair < config.height_tol, fit[None, :], np.inf)
    lower, _ = np.unravel_index(int(np.argmin(score)), score.shape)
    hidden = base + float(heights[lower])
    return [*accepted, (hidden, base), (top, hidden)]


def split_levels(
    pts: np.ndarray, up: np.ndarray, heights: np.ndarray, footprints: np.ndarray, px: float,
    config: SegmentConfig, noise: float = 0.0,
) -> tuple[np.ndarray, list[float]]:
    """Sub-segment index (M,) of each point (x, y, height) of one component, by level;
    with fewer than two accepted levels, all zeros. Also returns the accepted levels.

    A point may belong to a level at or above it whose object reaches down to it (a
    level standing on a lower one spans only the heights between them); of those, to
    the lowest whose top surface lies over it, else to the nearest in plan. Heights
    are compared with the tolerance ``max(level_gap / 2, 3 * noise)``, ``noise`` the
    depth noise std."""
    is_up = up >= config.up_cos
    found = _levels(pts[is_up], heights, footprints, config)
    levels = [lv for lv, _ in found]
    if len(levels) < 2:
        return np.zeros(len(pts), dtype=np.intp), levels
    lv = np.asarray(levels)
    base = np.asarray([b for _, b in found])
    tops = pts[is_up]
    owner = np.argmin(np.abs(tops[:, 2][:, None] - lv[None, :]), axis=1)
    near = np.abs(tops[:, 2] - lv[owner]) < config.level_gap
    dists = np.full((len(pts), len(lv)), np.inf)
    for k in range(len(lv)):
        surf = tops[near & (owner == k), :2]
        if len(surf):
            dists[:, k], _ = cKDTree(surf).query(pts[:, :2], k=1)
    tol = max(config.level_gap / 2, 3 * noise)
    z = pts[:, 2:3]
    allowed = (lv[None, :] >= z - tol) & ((base[None, :] == 0.0) | (z > base[None, :] + tol))
    allowed[~allowed.any(axis=1), -1] = True  # above every level: rims, noise
    under = allowed & (dists < config.under_radius + 1.5 * px)
    first = np.where(under.any(axis=1), np.argmax(under, axis=1), -1)
    masked = np.where(allowed, dists, np.inf)
    # nearest allowed level in plan; the lowest allowed one where no level has a surface
    nearest = np.where(np.isfinite(masked).any(axis=1), np.argmin(masked, axis=1), np.argmax(allowed, axis=1))
    return np.where(first >= 0, first, nearest), levels


def _implausible(pts: np.ndarray, footprints: np.ndarray, heights: np.ndarray,
                 support: float, config: SegmentConfig) -> bool:
    """True when no single episode object can be this segment (see module doc)."""
    (_, _), (w, h), _ = cv2.minAreaRect(pts[:, :2].astype(np.float32))  # no flying pixels left
    ext = np.array([max(w, h), min(w, h)])
    fits = np.any(np.all(ext[None, :] <= footprints + config.footprint_margin, axis=1))
    top = float(np.percentile(pts[:, 2], 98.0)) - support
    single = np.min(np.abs(top - heights)) < config.height_tol
    pair = np.min(np.abs(top - (heights[:, None] + heights[None, :]))) < config.height_tol
    return (not fits) or (pair and not single)


def split_colour(rgb: np.ndarray, pts: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """Two-way k-means labels (M,) on Lab colour and position of one segment's pixels."""
    lab = cv2.cvtColor(rgb.reshape(-1, 1, 3), cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float32)
    pos = (pts - pts.mean(axis=0)) / 0.02  # 2 cm of position ~ one unit
    feats = np.hstack([config.colour_weight * lab / 20.0, pos]).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 1e-3)
    cv2.setRNGSeed(0)
    _, lbl, _ = cv2.kmeans(feats, 2, None, crit, 3, cv2.KMEANS_PP_CENTERS)
    return lbl.ravel().astype(np.intp)


def segment(
    cloud: Cloud,
    rgb: np.ndarray,
    depth: np.ndarray,
    fx: float,
    heights: np.ndarray,
    footprints: np.ndarray,
    config: SegmentConfig = SegmentConfig(),
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) object labels 1..S (0: none), components split by level and colour, and
    each pixel's surface-normal cosine with the table normal (for the top faces).

    ``heights`` (N,) and ``footprints`` (N, 2: long, short) are the episode objects'
    catalogue sizes.
    """
    comps = components(cloud, fx, depth, config)
    up = _normals_up(cloud, comps)
    out = np.zeros_like(comps)
    n_out = 0
    for k, box in enumerate(ndimage.find_objects(comps), start=1):
        if box is None:
            continue
        rr, cc = np.nonzero(comps[box] == k)
        rows, cols = rr + box[0].start, cc + box[1].start
        pts = np.column_stack([cloud.points[rows, cols, :2], cloud.height[rows, cols]])
        px = float(np.median(depth[rows, cols])) / fx
        sub, levels = split_levels(pts, up[rows, cols], heights, footprints, px, config, cloud.sigma_depth)
        for j in range(int(sub.max()) + 1):
            m = sub == j
            if m.sum() < config.min_pixels:
                continue
            parts = np.zeros(int(m.sum()), dtype=np.intp)
            # what the part stands on: the level below it, else the table when its
            # lowest points reach down to it, else (held, or on an unseen object) itself
            low = lowest(pts[m, 2])
            margin = float(np.median(cloud.margin[rows[m], cols[m]]))
            if float(np.percentile(pts[m, 2], 98.0)) < margin + 0.5 * heights.min():
                continue  # lower than half of any object above the noise: table noise
            on_table = low < margin + 0.5 * heights.min()
            support = levels[j - 1] if j > 0 else (0.0 if on_table else low)
            if _implausible(pts[m], footprints, heights, support, config):
                cand = split_colour(rgb[rows[m], cols[m]], pts[m], config)
                if min(np.bincount(cand, minlength=2)) >= config.min_pixels:
                    parts = cand
            for q in range(int(parts.max()) + 1):
                sel = np.flatnonzero(m)[parts == q]
                if len(sel) >= config.min_pixels:
                    n_out += 1
                    out[rows[sel], cols[sel]] = n_out
    return out, up
