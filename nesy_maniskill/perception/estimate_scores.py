"""How good an object estimate's geometry is, against the true box: the scores of
``bench perception``'s ``geometry`` block.

Pure functions of an :class:`~nesy_maniskill.symbolic.atoms.ObjectEstimate` and the
true centre, yaw, size and shape (which the bench reads from the simulator to score;
nothing here reads it). Conventions, so that every translator is scored alike:

* position error: the distance of the estimated centre from the true box centre;
* yaw error (boxes only): of the long sides' directions, modulo pi (a box is the same
  turned by half a turn), modulo pi/2 where the true footprint's sides differ by less
  than ``SQUARE_RATIO`` (a square has no long side); an estimate's long side is whichever
  of its size's horizontal sides is longer, so the fit's model axes and a measured
  box's long side compare alike;
* size error: the largest error of the three extents, footprint sides compared long to
  long and short to short (only for estimates named right: a wrong identity's size
  measures the identity);
* inside the 95 % region: the estimate's own test
  (:meth:`~nesy_maniskill.symbolic.atoms.ObjectEstimate.within_95`), None without a covariance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle

SQUARE_RATIO = 0.1
VISIBLE = 0.9
"""The true visibility from which an object counts as visible (``visible_position_error_m``)."""


@dataclass(frozen=True)
class EstimateScore:
    """One estimate's scores (metres, degrees); ``visibility`` is the object's true one;
    ``yaw_error_deg`` None for a shape with no yaw, ``size_error`` None where the
    estimate names another object, ``inside_95`` None without a covariance."""

    position_error: float
    visibility: float
    yaw_error_deg: float | None
    size_error: float | None
    inside_95: bool | None


def _long_side_yaw(yaw: float, size: Sequence[float]) -> float:
    return yaw if size[0] >= size[1] else yaw + math.pi / 2


def yaw_error_deg(est: ObjectEstimate, true_yaw: float, true_size: Sequence[float]) -> float:
    """The unsigned yaw error of a box estimate, in degrees (see the module doc)."""
    long_side, short_side = max(true_size[:2]), min(true_size[:2])
    period = math.pi / 2 if long_side - short_side < SQUARE_RATIO * long_side else math.pi
    d = _long_side_yaw(est.yaw, est.size) - _long_side_yaw(true_yaw, true_size)
    return abs(math.degrees(wrap_angle(d, period)))


def size_error(est: ObjectEstimate, true_size: Sequence[float]) -> float:
    """The largest extent error (m), footprint sides compared in order of length."""
    a = np.array([*sorted(est.size[:2], reverse=True), est.size[2]])
    b = np.array([*sorted(true_size[:2], reverse=True), true_size[2]])
    return float(np.max(np.abs(a - b)))


def score_estimate(
    est: ObjectEstimate, centre: Sequence[float], yaw: float, size: Sequence[float], shape: str,
    visibility: float, named_right: bool,
) -> EstimateScore:
    """The scores of ``est`` against an object with true box ``centre``, ``yaw``,
    ``size`` and ``shape`` (``box`` or ``cylinder``) and true ``visibility``."""
    return EstimateScore(
        position_error=float(np.linalg.norm(np.asarray(est.position) - np.asarray(centre))),
        visibility=float(visibility),
        yaw_error_deg=yaw_error_deg(est, yaw, size) if shape == "box" else None,
        size_error=size_error(est, size) if named_right else None,
        inside_95=est.within_95(centre),
    )


_STATS = {
    "median": np.median,
    "p90": lambda e: np.percentile(e, 90),
    "max": np.max,
    "within_1cm": lambda e: np.mean(e < 0.01),
}


def _stats(values: list[float], keys: Sequence[str]) -> dict[str, float | int]:
    if not values:
        return {"n": 0}
    e = np.asarray(values, dtype=np.float64)
    return {"n": int(e.size), **{k: float(_STATS[k](e)) for k in keys}}


def geometry_summary(scores: Sequence[EstimateScore]) -> dict:
    """The ``geometry`` block: ``position_error_m`` and ``visible_position_error_m``
    (median, p90, max, within_1cm), ``yaw_error_deg.median`` (boxes), ``size_error_m.median``
    (named right), ``coverage_95`` (share inside the 95 % region, of the estimates with a
    covariance; None where none has one), each with its count ``n``."""
    keys = ("median", "p90", "max", "within_1cm")
    covered = [s.inside_95 for s in scores if s.inside_95 is not None]
    return {
        "position_error_m": _stats([s.position_error for s in scores], keys),
        "visible_position_error_m": _stats([s.position_error for s in scores if s.visibility >= VISIBLE], keys),
        "yaw_error_deg": _stats([s.yaw_error_deg for s in scores if s.yaw_error_deg is not None], ("median",)),
        "size_error_m": _stats([s.size_error for s in scores if s.size_error is not None], ("median",)),
        "coverage_95": float(np.mean(covered)) if covered else None,
        "n_with_covariance": len(covered),
    }
