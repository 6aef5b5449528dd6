"""What each segment looks like geometrically: top, lowest point, support, footprint,
top-face shape and how much of its outline is hidden.

Heights are above the fitted table plane. The *support* of a segment is the highest
surface under it below its lowest point: the top of another segment whose footprint
holds its centre (grown by half its short side, beyond which it would tip over), else
the table (0); ``support_label`` says which (0: the table). The outline tests follow :mod:`nesy_maniskill.perception.geometric`:
an outline pixel is occluded when its neighbour outside the segment is a nearer
candidate pixel standing higher than the segment's lowest point, or the image border.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from nesy_maniskill.perception.geometry import oriented_footprint
from nesy_maniskill.perception.rgbd.cloud import Cloud

_SHIFTS = ((0, 1), (0, -1), (1, 0), (-1, 0))


@dataclass(frozen=True, eq=False)
class SegmentMeasure:
    """One segment's geometry (metres, heights above the table plane)."""

    label: int
    rows: np.ndarray
    cols: np.ndarray
    top: float
    low: float
    support: float
    centre_xy: np.ndarray
    extents: np.ndarray  # long, short
    yaw: float
    px: float  # metres per pixel at the segment
    top_fill: float  # top-face area over its bounding rectangle's (disc: pi/4, box: 1)
    up_share: float  # share of pixels on the top face
    occluded: float  # share of the outline hidden by nearer things or the border
    low_occluded: float  # the same along the lowest 1.5 cm
    truncated: float  # share of the outline on the image border
    support_label: int = 0  # the segment it stands on, 0: the table

    @property
    def n_pixels(self) -> int:
        return len(self.rows)

    @property
    def height(self) -> float:
        """Top above what it stands on."""
        return self.top - self.support


def lowest(heights: np.ndarray, rank: int = 5) -> float:
    """The ``rank``-th lowest height: a segment's bottom, robust to a few stray points.
    (A percentile is not: a box seen mostly from above has few points low down.)"""
    k = min(rank, len(heights)) - 1
    return float(np.partition(heights, k)[k])


def _top_fill(xy: np.ndarray) -> float:
    if len(xy) < 5:
        return 1.0
    pts = xy.astype(np.float32)
    hull = cv2.convexHull(pts)
    (_, _), (w, h), _ = cv2.minAreaRect(pts)
    return float(cv2.contourArea(hull) / max(w * h, 1e-9))


def _outline(
    labels: np.ndarray, k: int, box: tuple[slice, slice], padded: tuple[np.ndarray, ...],
    low: float, margin: float,
) -> tuple[float, float, float]:
    """Shares of segment ``k``'s outline hidden, on the border, and hidden low down;
    ``padded`` are the one-pixel-padded candidate, depth, height and in-image arrays."""
    r0, r1 = box[0].start, box[0].stop + 2  # padded rows r0 .. r1 cover box +- 1
    c0, c1 = box[1].start, box[1].stop + 2
    inside = np.pad(labels[box] == k, 1)
    cand, d, z, img = (a[r0:r1, c0:c1] for a in padded)
    c = (slice(1, -1), slice(1, -1))
    outline = np.zeros(inside[c].shape, dtype=bool)
    hidden = np.zeros_like(outline)
    cut = np.zeros_like(outline)
    me = inside[c]
    for dr, dc in _SHIFTS:
        nb = (slice(1 + dr, inside.shape[0] - 1 + dr), slice(1 + dc, inside.shape[1] - 1 + dc))
        other = me & ~inside[nb]
        off = ~img[nb]
        blocker = cand[nb] & (d[nb] < d[c] - margin) & (z[nb] > low + 0.01)
        outline |= other
        hidden |= other & (blocker | off)
        cut |= other & off
    n = int(outline.sum())
    if n == 0:
        return 0.0, 0.0, 0.0
    lowband = outline & (z[c] <= low + 0.015)
    n_low = int(lowband.sum())
    low_share = float((hidden & lowband).sum()) / n_low if n_low else 0.0
    return float(hidden.sum()) / n, float(cut.sum()) / n, low_share


def measure_segments(
    labels: np.ndarray, up: np.ndarray, cloud: Cloud, depth: np.ndarray, fx: float,
    up_cos: float = 0.9, band: float = 0.004,
) -> list[SegmentMeasure]:
    """Measure every segment of ``labels`` (1..S); ``up`` is each pixel's normal-up cosine."""
    raw = []
    margin = max(0.005, 3 * cloud.sigma_depth)
    padded = (
        np.pad(cloud.candidate, 1),
        np.pad(np.where(depth > 0, depth, np.inf), 1, constant_values=np.inf),
        np.pad(np.nan_to_num(cloud.height, nan=-np.inf), 1, constant_values=-np.inf),
        np.pad(np.ones(labels.shape, dtype=bool), 1),
    )
    for k, box in enumerate(ndimage.find_objects(labels), start=1):
        if box is None:
            continue
        rr, cc = np.nonzero(labels[box] == k)
        rows, cols = rr + box[0].start, cc + box[1].start
        xy = cloud.points[rows, cols, :2]
        h = cloud.height[rows, cols]
        is_up = up[rows, cols] >= up_cos
        low, hi = lowest(h), float(np.percentile(h, 98.0))
        top_pts = is_up & (h >= hi - max(band, 4 * cloud.sigma_depth) - 0.01)
        top = float(np.median(h[top_pts])) if top_pts.sum() >= 5 else float(hi)
        centre, ext, yaw = oriented_footprint(xy, 1.0, 99.0)
        px = float(np.median(depth[rows, cols])) / fx
        occ, cut, low_occ = _outline(labels, k, box, padded, float(low), margin)
        raw.append(dict(
            label=k, rows=rows, cols=cols, top=top, low=float(low), centre_xy=centre,
            extents=ext + px, yaw=yaw, px=px, top_fill=_top_fill(xy[top_pts]),
            up_share=float(top_pts.mean()), occluded=occ, low_occluded=low_occ, truncated=cut,
        ))
    out = []
    for r in raw:
        support, below = 0.0, 0
        for q in raw:
            if q is r or q["top"] > r["low"] + 0.015 or q["top"] <= support:
                continue
            axes = np.array([[np.cos(q["yaw"]), np.sin(q["yaw"])], [-np.sin(q["yaw"]), np.cos(q["yaw"])]])
            local = np.abs(axes @ (r["centre_xy"] - q["centre_xy"]))
            if np.all(local <= q["extents"] / 2 + r["extents"].min() / 2):
                support, below = q["top"], q["label"]
        out.append(SegmentMeasure(support=support, support_label=below, **r))
    return out
