"""Relation probabilities from estimated boxes whose every number carries a std.

The ground-truth definitions (:mod:`nesy_maniskill.symbolic.predicates`) are threshold
tests on box geometry: ``|bottom_a - top_b| < 2 cm``, ``dy > 2 cm``, ``distance < 15 cm``.
Perception sees each quantity only up to an error. Treating the error of a margin
``m`` (how far the estimate is on the true side of the threshold) as Gaussian with
std ``s`` gives ``P(test passes) = Phi(m / s)``: a margin of two stds is 98 %, no margin
is a coin flip. So the probabilities are as sharp as the geometry is well measured,
and the stds (from pixel counts, occlusion and depth noise) are what make them honest.

Tests are combined as if independent: ``On = P(resting height) * P(centre above top)
* P(footprints overlap)``; ``Touching`` is resting contact either way or side contact;
``LeftOf`` requires the pair not to be stacked; ``Clear(b) = prod_a (1 - On(a, b))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from nesy_maniskill.perception.geometry import aabb_of_rects, rect_separation
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.predicates import CLOSE_DIST, LEFT_MARGIN, ON_Z_TOL, TOUCH_GAP


@dataclass(frozen=True, eq=False)
class BoxEstimates:
    """N estimated upright boxes with per-object stds (metres).

    ``sigma_xy`` is the std of every horizontal coordinate (centre and faces);
    ``sigma_top``/``sigma_bottom`` those of the top and bottom heights.
    """

    centre_xy: np.ndarray  # (N, 2)
    extents: np.ndarray  # (N, 2) along yaw and across
    yaw: np.ndarray  # (N,)
    bottom: np.ndarray  # (N,)
    top: np.ndarray  # (N,)
    sigma_xy: np.ndarray  # (N,)
    sigma_top: np.ndarray  # (N,)
    sigma_bottom: np.ndarray  # (N,)

    def __post_init__(self) -> None:
        n = len(self.yaw)
        for name in (
            "centre_xy",
            "extents",
            "yaw",
            "bottom",
            "top",
            "sigma_xy",
            "sigma_top",
            "sigma_bottom",
        ):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            want = (n, 2) if name in ("centre_xy", "extents") else (n,)
            if arr.shape != want or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite with shape {want}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        for name in ("sigma_xy", "sigma_top", "sigma_bottom"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"{name} must be > 0")

    @property
    def n(self) -> int:
        return len(self.yaw)


def _within(mu: np.ndarray, tol: float, s: np.ndarray) -> np.ndarray:
    """P(|X| < tol) for X ~ N(mu, s^2)."""
    return ndtr((tol - mu) / s) - ndtr((-tol - mu) / s)


def soft_relations(boxes: BoxEstimates) -> dict[Relation, np.ndarray]:
    """Probabilities per relation, dense like ``ProbabilisticSymbolicState.probs``."""
    n = boxes.n
    eye = np.eye(n, dtype=bool)
    sxy = np.hypot(boxes.sigma_xy[:, None], boxes.sigma_xy[None, :])

    # resting: a's bottom within ON_Z_TOL of b's top, and footprints overlapping
    gap_z = boxes.bottom[:, None] - boxes.top[None, :]
    s_gap = np.hypot(boxes.sigma_bottom[:, None], boxes.sigma_top[None, :])
    p_height = _within(gap_z, ON_Z_TOL, s_gap)
    lo, hi = aabb_of_rects(boxes.centre_xy, boxes.extents, boxes.yaw)
    overlap = np.minimum(hi[:, None], hi[None, :]) - np.maximum(lo[:, None], lo[None, :])
    p_overlap = np.prod(ndtr(overlap / sxy[..., None]), axis=-1)
    cz = (boxes.bottom + boxes.top) / 2
    s_cz = 0.5 * np.hypot(boxes.sigma_bottom, boxes.sigma_top)
    p_above = ndtr(
        (cz[:, None] - boxes.top[None, :]) / np.hypot(s_cz[:, None], boxes.sigma_top[None, :])
    )
    resting = p_height * p_overlap
    on = np.where(eye, 0.0, resting * p_above)

    # touching: resting contact either way, or side contact of overlapping height ranges
    sep = rect_separation(boxes.centre_xy, boxes.extents, boxes.yaw)
    oz = np.minimum(boxes.top[:, None], boxes.top[None, :]) - np.maximum(
        boxes.bottom[:, None], boxes.bottom[None, :]
    )
    s_oz = np.hypot(
        np.hypot(boxes.sigma_top[:, None], boxes.sigma_top[None, :]),
        np.hypot(boxes.sigma_bottom[:, None], boxes.sigma_bottom[None, :]),
    )
    side = ndtr((TOUCH_GAP - sep) / sxy) * ndtr(oz / s_oz)
    touching = 1.0 - (1.0 - resting) * (1.0 - resting.T) * (1.0 - side)
    touching = np.where(eye, 0.0, touching)

    stacked = 1.0 - (1.0 - on) * (1.0 - on.T)
    dy = boxes.centre_xy[:, None, 1] - boxes.centre_xy[None, :, 1]
    left_of = np.where(eye, 0.0, ndtr((dy - LEFT_MARGIN) / sxy) * (1.0 - stacked))
    dist = np.linalg.norm(boxes.centre_xy[:, None] - boxes.centre_xy[None, :], axis=-1)
    close_to = np.where(eye, 0.0, ndtr((CLOSE_DIST - dist) / sxy))
    clear = np.prod(1.0 - on, axis=0)
    return {
        Relation.ON: on,
        Relation.LEFT_OF: left_of,
        Relation.CLOSE_TO: close_to,
        Relation.CLEAR: clear,
        Relation.TOUCHING: touching,
    }
