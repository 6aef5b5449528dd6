"""Inputs of the learned translator that are computed, not learned: boxes, 3D points, edges.

Everything here is used identically when the dataset is written, during training and
at inference, so the network never sees features computed one way in training and
another way on the robot.

Boxes are ``(cx, cy, w, h)`` normalised by the image width and height (x right, y
down), so they do not depend on the resolution the network runs at. A pixel
``(row, col)`` covers ``[col, col + 1) x [row, row + 1)``, so the box of a segment is
``[min col, max col + 1) x [min row, max row + 1)``.

The 3D point of an object is the per-coordinate median of its segment's back-projected
pixels (world frame: x away from the robot, y to its left, z up; metres): the centre
of its visible surface, robust to the dropped and noisy pixels of a depth sensor.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage
from scipy.optimize import linear_sum_assignment

from nesy_maniskill.perception.geometry import backproject_pixels

EDGE_FEATURES: tuple[str, ...] = (
    "dx",  # 0  2D centre offset cx_i - cx_j (image width units)
    "dy",  # 1  2D centre offset cy_i - cy_j (image height units; +: i lower in the image)
    "dist2d",  # 2  hypot(dx, dy)
    "w_i",  # 3  box sizes
    "h_i",  # 4
    "w_j",  # 5
    "h_j",  # 6
    "log_w_ratio",  # 7  log(w_i / w_j)
    "log_h_ratio",  # 8  log(h_i / h_j)
    "dX",  # 9  3D offset X_i - X_j (world, decimetres)
    "dY",  # 10
    "dZ",  # 11 (+: i higher than j)
    "dist3d",  # 12 |(dX, dY, dZ)|
    "iou",  # 13 IoU of the two boxes
    "norm_dist",  # 14 dist2d / diagonal of the smallest box enclosing both (in [0, 1))
    "sin_angle",  # 15 sin(atan2(dy, dx)): direction from j to i in the image
    "cos_angle",  # 16 cos(atan2(dy, dx))
    "elevation",  # 17 atan2(dZ, hypot(dX, dY)) in radians: is i above or below j
)
"""The 18 features of the ordered pair (i, j) = (subject, object), e.g. On(i, j).

The paper's list (2D offsets and distance; the four box sizes; two log size ratios; 3D
offsets and distance; IoU; normalised centre distance; angle) has 16 numbers. Here the
image-plane angle is encoded as (sin, cos), which is continuous where atan2 jumps from
pi to -pi, and the 3D elevation angle is added, since "above" is what On is about:
18 in all. 3D offsets are in decimetres so that their scale matches the others (O(1)).
"""
NUM_EDGE_FEATURES = len(EDGE_FEATURES)
METRES_TO_FEATURE = 10.0
"""3D offsets enter the edge features in decimetres."""
_EPS = 1e-3  # smallest box side (normalised) in the log ratios


def segmentation_boxes(
    segmentation: np.ndarray, ids: np.ndarray | list[int], min_pixels: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised boxes (n, 4) of the segments ``ids`` and their pixel counts (n,).

    Segments with fewer than ``min_pixels`` pixels get a zero box (they are unseen).
    """
    seg = np.asarray(segmentation)
    ids = np.asarray(ids, dtype=np.int64)
    h, w = seg.shape
    boxes = np.zeros((len(ids), 4), dtype=np.float32)
    counts = np.zeros(len(ids), dtype=np.int64)
    if len(ids) == 0:
        return boxes, counts
    top = int(max(ids.max(), 0))
    labels = np.where((seg > 0) & (seg <= top), seg, 0)
    slices = ndimage.find_objects(labels, max_label=top) if top > 0 else []
    for k, sid in enumerate(ids):
        if sid <= 0 or slices[sid - 1] is None:
            continue
        rs, cs = slices[sid - 1]
        n = int((labels[rs, cs] == sid).sum())
        counts[k] = n
        if n < min_pixels:
            continue
        boxes[k] = (
            (cs.start + cs.stop) / (2 * w),
            (rs.start + rs.stop) / (2 * h),
            (cs.stop - cs.start) / w,
            (rs.stop - rs.start) / h,
        )
    return boxes, counts


def mask_points(
    depth: np.ndarray,
    segmentation: np.ndarray,
    ids: np.ndarray | list[int],
    intrinsics: np.ndarray,
    cam2world: np.ndarray,
    min_pixels: int = 1,
) -> np.ndarray:
    """(n, 3) median back-projected point of each segment (NaN with < ``min_pixels``).

    Only pixels with valid (positive) depth count.
    """
    depth = np.asarray(depth, dtype=np.float64)
    seg = np.asarray(segmentation)
    out = np.full((len(ids), 3), np.nan)
    valid = depth > 0
    for k, sid in enumerate(np.asarray(ids, dtype=np.int64)):
        rows, cols = np.nonzero((seg == sid) & valid)
        if sid <= 0 or len(rows) < min_pixels:
            continue
        pts = backproject_pixels(rows, cols, depth[rows, cols], intrinsics, cam2world)
        out[k] = np.median(pts, axis=0)
    return out


def box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """IoU of boxes ``(..., 4)`` and ``(..., 4)`` (broadcast), in (cx, cy, w, h)."""
    a0, a1 = a[..., :2] - a[..., 2:] / 2, a[..., :2] + a[..., 2:] / 2
    b0, b1 = b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2
    inter = (torch.minimum(a1, b1) - torch.maximum(a0, b0)).clamp(min=0).prod(-1)
    union = a[..., 2:].prod(-1) + b[..., 2:].prod(-1) - inter
    return inter / union.clamp(min=1e-9)


def edge_features(boxes: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(..., M, M, 18) features of every ordered pair, see :data:`EDGE_FEATURES`.

    ``boxes`` (..., M, 4) are normalised (cx, cy, w, h); ``points`` (..., M, 3) world
    points in metres. Entry ``[..., i, j, :]`` describes the pair (i, j). Diagonal
    entries are computed like any other (the GNN masks them out).
    """
    bi, bj = boxes[..., :, None, :], boxes[..., None, :, :]
    d2 = bi[..., :2] - bj[..., :2]
    dist2d = d2.norm(dim=-1, keepdim=True)
    wi, hi = bi[..., 2:3], bi[..., 3:4]
    wj, hj = bj[..., 2:3], bj[..., 3:4]
    sizes = torch.cat(torch.broadcast_tensors(wi, hi, wj, hj), dim=-1)
    log_ratio = torch.cat(
        [torch.log(wi.clamp(min=_EPS) / wj.clamp(min=_EPS)),
         torch.log(hi.clamp(min=_EPS) / hj.clamp(min=_EPS))], dim=-1
    )
    d3 = (points[..., :, None, :] - points[..., None, :, :]) * METRES_TO_FEATURE
    dist3d = d3.norm(dim=-1, keepdim=True)
    iou = box_iou(bi, bj)[..., None]
    lo = torch.minimum(bi[..., :2] - bi[..., 2:] / 2, bj[..., :2] - bj[..., 2:] / 2)
    hi_ = torch.maximum(bi[..., :2] + bi[..., 2:] / 2, bj[..., :2] + bj[..., 2:] / 2)
    norm_dist = dist2d / (hi_ - lo).norm(dim=-1, keepdim=True).clamp(min=1e-9)
    angle = torch.atan2(d2[..., 1:2], d2[..., 0:1])
    elevation = torch.atan2(d3[..., 2:3], d3[..., :2].norm(dim=-1, keepdim=True))
    return torch.cat(
        [d2, dist2d, sizes, log_ratio, d3, dist3d, iou, norm_dist,
         torch.sin(angle), torch.cos(angle), elevation],
        dim=-1,
    )


MATCH_L1_WEIGHT = 1.0
"""Weight of the L1 box distance next to ``1 - IoU`` in the matching cost."""


def match_cost(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(Q, T) cost of giving target box t to predicted box q: ``1 - IoU + L1``.

    IoU decides whenever boxes overlap; the L1 term (``MATCH_L1_WEIGHT``) orders the
    many pairs of disjoint boxes, for which IoU is 0 alike (early in training, or
    for a weak network), by how far apart they are.
    """
    p = torch.as_tensor(np.asarray(pred, dtype=np.float32))[:, None, :]
    t = torch.as_tensor(np.asarray(target, dtype=np.float32))[None, :, :]
    iou = box_iou(p, t).numpy()
    l1 = np.abs(np.asarray(pred)[:, None, :] - np.asarray(target)[None, :, :]).sum(-1)
    return (1.0 - iou) + MATCH_L1_WEIGHT * l1


def match_slots(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Slot index (T,) given to each target box by Hungarian matching on :func:`match_cost`.

    Needs at least as many predicted boxes (query slots) as targets.
    """
    pred, target = np.asarray(pred), np.asarray(target)
    if len(target) > len(pred):
        raise ValueError(f"{len(target)} objects but only {len(pred)} query slots to match them to")
    if len(target) == 0:
        return np.zeros(0, dtype=np.int64)
    rows, cols = linear_sum_assignment(match_cost(pred, target))
    slots = np.empty(len(target), dtype=np.int64)
    slots[cols] = rows
    return slots
