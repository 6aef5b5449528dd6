"""How likely a top-down grasp or a placement is to work, from the estimates' covariances.

A pick closes the fingers across a chosen *closing direction* at the estimated centre.
It works when both open fingers come down beside the true object, not on it: the
object's half-width across the fingers plus its lateral error must stay within half the
opening (the slack is ``(opening - width) / 2`` on each side), and when the finger tips
end below the true top without striking what the object stands on. An error in yaw turns
the footprint under the fingers and so widens it across them; only the part of the
footprint between the finger pads' faces (``pad_half_width`` either side of the
centre, along the fingers) counts, so a long object turned a little widens by the pad's
width times the turn, not by its length.

These are pure functions of plain numbers (:class:`Gripper`) and
:class:`~nesy_maniskill.symbolic.atoms.ObjectEstimate` values, in the planning layer so
that the skills (which pass the robot's measured hand) and the policies (which may not
import the skills) weigh an action alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from nesy_maniskill.symbolic.atoms import EXACT_STD, ObjectEstimate, wrap_angle

ROUND_YAW_STD = 0.3
"""A yaw std (rad) above which a square footprint is taken as round. Perception states a
uniform half turn (std pi / sqrt(12), 0.91) for shapes without a yaw (cylinders), and each
fusion of two such looks divides the variance by two; a box seen at all is known to well
within this, so a square footprint this unsure of its yaw is a cylinder's (a square box
taken for round is judged as if it were a quarter turn narrower at most)."""
ROUND_TOL = 0.01
"""A footprint whose sides differ by less than this (m), with no known yaw, is taken as
round (as the skills' grasp choice takes square footprints, ``skills.geometry.SQUARE_TOL``)."""
YAW_NODES = 24
"""Gauss-Hermite nodes over the yaw error: deterministic, and exact to far below a
percent for the smooth widths here."""


@dataclass(frozen=True)
class Gripper:
    """A parallel-jaw hand as plain numbers (m): what weighing a pick needs of it.

    The skills build it from the robot's measured hand (``skills.robots.HandGeometry``);
    a policy that cannot import the skills is handed the same numbers as data.
    """

    max_opening: float  # between the open finger pads
    pad_half_width: float  # a finger's half-extent along its face (TCP x)
    tip_below_tcp: float  # how far the finger tips reach past the TCP

    def __post_init__(self) -> None:
        if self.max_opening <= 0 or self.pad_half_width < 0 or self.tip_below_tcp < 0:
            raise ValueError(f"gripper sizes must be positive, got {self}")


@dataclass(frozen=True)
class GraspOdds:
    """The chance that the fingers straddle the object (``lateral``) and that their tips
    end between its support and its top (``height``), errors across and along z taken
    as independent."""

    lateral: float
    height: float

    @property
    def probability(self) -> float:
        return self.lateral * self.height


def half_width_across(
    half_sides: Sequence[float], turn: float | np.ndarray, pad_half_width: float
) -> np.ndarray:
    """Half-width, along the closing direction, of the part of a footprint that lies between
    the finger pads: a rectangle of half-sides ``(a, b)`` whose ``a`` side is turned by
    ``turn`` (rad) from the closing direction, cut to the strip of ``pad_half_width``
    either side of its centre along the fingers.

    The farthest point is a corner while that corner lies in the strip (``a cos + b sin``),
    else where the rectangle's edge leaves the strip. Vectorised over ``turn``.
    """
    a, b = float(half_sides[0]), float(half_sides[1])
    t = float(pad_half_width)
    th = np.abs((np.asarray(turn, dtype=np.float64) + np.pi / 2) % np.pi - np.pi / 2)  # in [0, pi/2]
    s, c = np.sin(th), np.cos(th)
    corner_along = a * s - b * c  # the far corner's offset along the fingers
    full = a * c + b * s
    with np.errstate(divide="ignore", invalid="ignore"):
        low = np.where(c > 1e-12, (a + t * s) / np.maximum(c, 1e-12), np.inf)  # leaves the strip through its b edge
        high = np.where(s > 1e-12, (b + t * c) / np.maximum(s, 1e-12), np.inf)  # through its a edge
    return np.where(corner_along < -t, low, np.where(corner_along > t, high, full))


def is_round(estimate: ObjectEstimate) -> bool:
    """Whether to take the estimate's footprint as round: square, and its yaw all but
    unknown (std above :data:`ROUND_YAW_STD`; an estimate with no covariance says nothing)."""
    sx, sy = estimate.size[0], estimate.size[1]
    cov = estimate.covariance
    return abs(sx - sy) < ROUND_TOL and cov is not None and cov[3][3] > ROUND_YAW_STD**2


def lateral_probability(
    half_sides: Sequence[float], turn: float, opening: float, pad_half_width: float,
    var_across: float, var_yaw: float = 0.0, cov_across_yaw: float = 0.0,
) -> float:
    """P(both fingers clear the object): the lateral error across the fingers ``e``
    (variance ``var_across``) within the slack ``opening / 2 - half_width`` on both sides,
    the half-width that of the footprint turned by ``turn`` plus the yaw error ``d``
    (variance ``var_yaw``, covariance with ``e`` ``cov_across_yaw``): ``e`` given ``d``
    is Gaussian, and ``d`` is integrated by Gauss-Hermite quadrature. 0 where the object
    is wider than the opening.
    """
    if var_yaw <= 0.0:
        nodes, weights, mean_gain = np.zeros(1), np.ones(1), 0.0
        std = np.sqrt(max(var_across, 0.0))
    else:
        x, w = np.polynomial.hermite.hermgauss(YAW_NODES)
        nodes, weights = np.sqrt(2.0 * var_yaw) * x, w / np.sqrt(np.pi)
        mean_gain = cov_across_yaw / var_yaw
        std = np.sqrt(max(var_across - cov_across_yaw**2 / var_yaw, 0.0))
    std = max(std, EXACT_STD)
    slack = opening / 2.0 - half_width_across(half_sides, turn + nodes, pad_half_width)
    mean = mean_gain * nodes
    inside = np.where(slack > 0, ndtr((slack - mean) / std) - ndtr((-slack - mean) / std), 0.0)
    return float(np.clip(weights @ inside, 0.0, 1.0))


def height_probability(bottom: float, top: float, tip_z: float, var_z: float) -> float:
    """P(the finger tips end between the true support and the true top): the estimate's
    z error ``e`` (variance ``var_z``, true minus estimated) moves both; the tips strike
    the support where ``e > tip_z - bottom`` and close above the object where
    ``e < tip_z - top``."""
    std = max(float(np.sqrt(max(var_z, 0.0))), EXACT_STD)
    return float(max(ndtr((tip_z - bottom) / std) - ndtr((tip_z - top) / std), 0.0))


def grasp_odds(estimate: ObjectEstimate, closing_angle: float, tcp_z: float, gripper: Gripper) -> GraspOdds | None:
    """The odds of a top-down grasp of ``estimate`` closing along ``closing_angle`` (world
    xy, rad) with the TCP at height ``tcp_z``; ``None`` where the estimate states no
    covariance (its error is unknown, not zero)."""
    cov = estimate.covariance_matrix
    if cov is None:
        return None
    across = np.array([np.cos(closing_angle), np.sin(closing_angle)])
    half = (estimate.size[0] / 2.0, estimate.size[1] / 2.0)
    var_across = float(across @ cov[:2, :2] @ across)
    if is_round(estimate):
        r = max(half)
        lateral = lateral_probability((r, r), 0.0, gripper.max_opening, 0.0, var_across)
    else:
        lateral = lateral_probability(
            half, wrap_angle(estimate.yaw - closing_angle), gripper.max_opening, gripper.pad_half_width,
            var_across, float(cov[3, 3]), float(across @ cov[:2, 3]),
        )
    z, h = estimate.position[2], estimate.size[2]
    height = height_probability(z - h / 2, z + h / 2, tcp_z - gripper.tip_below_tcp, float(cov[2, 2]))
    return GraspOdds(lateral, height)


def in_hand_variance(estimate: ObjectEstimate, closing_angle: float) -> float | None:
    """The variance of a grasped object's position along the finger faces: the fingers
    centre it across the closing direction, so of the pick-time estimate's xy error only
    the part along the fingers stays; ``None`` where the estimate states no covariance."""
    cov = estimate.covariance_matrix
    if cov is None:
        return None
    along = np.array([-np.sin(closing_angle), np.cos(closing_angle)])
    return float(along @ cov[:2, :2] @ along)


def place_probability(
    in_hand_var: float, closing_angle: float, support: ObjectEstimate,
    execution_std: Sequence[float] = (0.0, 0.0), offset: Sequence[float] = (0.0, 0.0),
) -> float | None:
    """P(the held object's centre comes down over the support's top), so that it stands
    there: aimed at the support's estimated centre plus ``offset`` (world xy), its error
    the sum of the in-hand error along the finger faces (``in_hand_var``, the hand closing
    along ``closing_angle`` at release), the placement's execution error
    (``execution_std`` along x and y) and the support's own xy error. The rectangle test
    is the product of the two marginals along the support's axes (exact where the error
    is independent along them). ``None`` where the support states no covariance.
    """
    cov_s = support.covariance_matrix
    if cov_s is None:
        return None
    along = np.array([-np.sin(closing_angle), np.cos(closing_angle)])
    cov = cov_s[:2, :2] + in_hand_var * np.outer(along, along) + np.diag(np.square(np.asarray(execution_std[:2], float)))
    c, s = np.cos(support.yaw), np.sin(support.yaw)
    axes = np.array([[c, s], [-s, c]])  # rows: the support's x and y axes
    mean = axes @ np.asarray(offset[:2], dtype=np.float64)
    p = 1.0
    for k in range(2):
        std = max(float(np.sqrt(axes[k] @ cov @ axes[k])), EXACT_STD)
        half = support.size[k] / 2.0
        p *= float(ndtr((half - mean[k]) / std) - ndtr((-half - mean[k]) / std))
    return p
