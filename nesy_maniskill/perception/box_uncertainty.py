"""How sure a measured box is: the one model from evidence quality to coordinate stds.

The privileged ``geometric`` translator (per object, from the simulator's segments) and
the sensor-only ``rgbd`` one (per segment it found) both estimate an upright box and
measure how good the evidence for it is: the depth noise, the pixel footprint at the
object's distance, the visible pixel count, the visibility, and the shares of the outline
hidden by nearer objects or cut by the image border. This module decides from those
whether the box's bottom snaps down to its support and sets the std of every coordinate,
which :mod:`~nesy_maniskill.perception.soft_relations` turns into relation probabilities.
Both translators' configs are a :class:`BoxUncertaintyConfig`, so its settings are named
and checked once and mean the same in both.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class BoxUncertaintyConfig:
    """The box-uncertainty settings (lengths in metres).

    ``base_std`` is the error floor of any coordinate; ``pixel_std`` the share of one
    pixel's footprint added to it; a share ``1 - visibility`` of the object unseen adds
    ``occlusion_std * sqrt(1 - visibility) * max(length, hidden_extent)`` (the seen
    length understates what may hide behind an occluder), and a share ``t`` of the
    outline on the image border ``truncation_std * t * max(length, hidden_extent)``
    (beyond the border nothing bounds the object); below ``full_pixels`` visible pixels
    every std grows as ``sqrt(full_pixels / n)``. The camera never sees an object's far
    side, so a box drawn round the seen points leans towards the camera by a share of its
    depth: ``far_side_std`` times the footprint's mean side is added along the horizontal
    view direction (:func:`box_covariance`). A bottom within ``snap_tol`` of the
    support under it, or whose lowest outline is hidden for more than
    ``bottom_occluded_share``, snaps down to that support. The defaults were chosen on
    150 rendered YCB scenes of the three tasks (reset seeds 1000-1149, which neither the
    tests nor the benchmark use; wrapper-default sensor noise) so that horizontal position
    errors are 0.75-1.25 stds (RMS z-score) in every visibility band, erring on the wide
    side for occluded objects.
    """

    snap_tol: float = 0.03
    far_side_std: float = 0.12
    bottom_occluded_share: float = 0.3
    base_std: float = 0.0015
    pixel_std: float = 0.3
    occlusion_std: float = 0.1
    truncation_std: float = 0.3
    hidden_extent: float = 0.15
    full_pixels: int = 150

    def __post_init__(self) -> None:
        for f in fields(BoxUncertaintyConfig):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
        if not isinstance(self.full_pixels, int) or self.full_pixels < 1:
            raise ValueError(f"full_pixels must be an integer >= 1, got {self.full_pixels!r}")
        if self.base_std <= 0:
            raise ValueError(f"base_std must be > 0, got {self.base_std!r}")
        for name in ("pixel_std", "occlusion_std", "truncation_std", "hidden_extent", "snap_tol", "far_side_std"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.bottom_occluded_share <= 1.0:
            raise ValueError(
                f"bottom_occluded_share must lie in [0, 1], got {self.bottom_occluded_share}"
            )

    def snaps(self, gap: float, low_occluded: float) -> bool:
        """Whether a bottom ``gap`` above its support, its lowest outline hidden for a
        share ``low_occluded``, rests on that support (the camera rarely sees a bottom)."""
        return gap <= self.snap_tol or low_occluded > self.bottom_occluded_share

    def measurement_std(self, px: float, sigma_depth: float, n_pixels: int) -> float:
        """The std of a seen coordinate (the top): floor, pixel footprint ``px`` and
        depth noise, inflated when fewer than ``full_pixels`` pixels were seen."""
        inflate = np.sqrt(max(1.0, self.full_pixels / n_pixels))
        return np.sqrt(self.base_std**2 + (self.pixel_std * px) ** 2 + sigma_depth**2) * inflate

    def position_std(self, meas: float, visibility: float, length: float, truncated: float) -> float:
        """The horizontal std: the measurement std ``meas`` plus what a share
        ``1 - visibility`` unseen and a share ``truncated`` of the outline on the image
        border may hide, over a box whose long side is ``length``."""
        reach = max(length, self.hidden_extent)
        return float(np.linalg.norm([
            meas,
            self.occlusion_std * np.sqrt(max(1.0 - visibility, 0.0)) * reach,
            self.truncation_std * truncated * reach,
        ]))


def bottom_std(meas: float, bridged: float) -> float:
    """The bottom's std: the measurement std and half the gap the snap bridged."""
    return float(np.hypot(meas, 0.5 * bridged))


def box_covariance(
    sigma_xy: float, sigma_top: float, sigma_bottom: float, length: float,
    view_xy: np.ndarray | None = None, far_side: float = 0.0,
) -> np.ndarray:
    """The (4, 4) covariance over (x, y, z, yaw) of a box with these stds whose long
    side is ``length``: x and y independent with ``sigma_xy``, plus ``far_side**2``
    along the horizontal view direction ``view_xy`` (from the camera to the box; the
    unseen far side, see :class:`BoxUncertaintyConfig`); the centre height, the mean of
    top and bottom, with half their stds in quadrature; the yaw of a side whose two ends
    each move by ``sigma_xy`` across it, ``sqrt(2) sigma_xy / length``, at most a uniform
    turn's modulo pi (the box is the same turned by half a turn)."""
    yaw = min(np.sqrt(2.0) * sigma_xy / max(length, 1e-6), np.pi / np.sqrt(12.0))
    cov = np.diag([sigma_xy**2, sigma_xy**2, (sigma_top**2 + sigma_bottom**2) / 4, yaw**2])
    if view_xy is not None and far_side > 0:
        u = np.asarray(view_xy, dtype=float)[:2]
        u = u / max(float(np.linalg.norm(u)), 1e-9)
        cov[:2, :2] += far_side**2 * np.outer(u, u)
    return cov
