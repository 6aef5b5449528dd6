"""A structured-light / active-stereo depth-noise model: each effect one pure function.

The effects and their parameters come from published characterisations of consumer depth
cameras, so a perception stack tuned on these images meets the errors a real one does:

- **Axial noise** grows quadratically with distance: ``sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2``
  metres, fitted on a Kinect over 0.5-3 m (Nguyen, Izadi & Lovell, "Modeling Kinect Sensor
  Noise for Improved 3D Reconstruction and Tracking", 3DIMPVT 2012, eq. 2). Below 0.4 m the
  fit stays near its 1.2 mm floor.
- **Lateral noise**: every pixel samples the true depth at a sub-pixel Gaussian shift, by
  bilinear remap, which also blends the two sides of an edge into "flying pixels"
  (ankurhanda/simkinect ``add_gaussian_shifts``, std 1/2 px; BlenderProc
  ``add_kinect_azure_noise`` uses the same with 1/4 px; Nguyen et al. measure ~0.8 px at 640 px).
- **Disparity quantisation**: the sensor matches in disparity ``d = f B / z`` to 1/8 px
  (Barron & Malik, "Intrinsic Scene Properties from a Single RGB-D Image", CVPR 2013;
  Bohg et al., "Robot Arm Pose Estimation through Pixel-Wise Part Classification", ICRA 2014;
  simkinect), so depth comes in steps ``dz = z^2 / (f B) * 1/8`` that widen with distance.
- **Holes** where the sensor gets no return: at depth discontinuities (the projector's
  shadow and matching failures; BlenderProc drops pixels whose 3x3 min/max depth differ by
  more than a threshold), on dark surfaces (BlenderProc: grey value below 15 of 255), and on
  surfaces seen at grazing angles (Nguyen et al.: noise rises steeply past ~70 degrees and
  data vanish towards 90; the normal is estimated from depth gradients).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Parameters of :func:`noisy_depth`; the defaults are the sources' (see the module)."""

    axial_base: float = 0.0012
    """m: sigma_z at ``axial_z0`` (Nguyen et al. 2012)."""
    axial_quadratic: float = 0.0019
    """m per m^2: growth of sigma_z with (z - axial_z0)^2 (Nguyen et al. 2012)."""
    axial_z0: float = 0.4
    """m: distance of the smallest axial noise (Nguyen et al. 2012)."""
    lateral_sigma_px: float = 0.5
    """px: std of each pixel's sub-pixel sampling shift per axis (simkinect)."""
    baseline: float = 0.075
    """m: projector-camera baseline B of the disparity (Kinect; simkinect)."""
    disparity_step_px: float = 1.0 / 8.0
    """px: the matcher's sub-pixel resolution (Barron & Malik 2013; simkinect)."""
    jump_threshold: float = 0.03
    """m: a pixel whose 3x3 neighbourhood spans more depth than this is a hole (BlenderProc
    uses 0.8 m at room scale; 3 cm drops the edges of table-top objects, as a D435 does)."""
    dark_threshold: int = 15
    """grey value (0-255) below which a surface returns no depth (BlenderProc)."""
    grazing_start_deg: float = 70.0
    """Angle between surface normal and viewing ray above which pixels start to drop."""
    grazing_end_deg: float = 85.0
    """Angle from which every pixel drops; the drop probability is linear in between."""
    min_range: float = 0.1
    """m: nearer than this the sensor gives nothing (D435 at low resolution: ~0.1 m)."""
    max_range: float = 3.0
    """m: farther than this the sensor gives nothing."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.grazing_start_deg < self.grazing_end_deg <= 90.0:
            raise ValueError(
                f"need 0 <= grazing_start_deg < grazing_end_deg <= 90, got {self.grazing_start_deg}, {self.grazing_end_deg}"
            )
        if not 0.0 < self.min_range < self.max_range:
            raise ValueError(f"need 0 < min_range < max_range, got {self.min_range}, {self.max_range}")


def axial_sigma(z: np.ndarray, config: DepthNoiseConfig) -> np.ndarray:
    """Nguyen et al.'s axial std (m) at depth ``z`` (m)."""
    return config.axial_base + config.axial_quadratic * (np.asarray(z) - config.axial_z0) ** 2


def add_axial_noise(depth: np.ndarray, rng: np.random.Generator, config: DepthNoiseConfig) -> np.ndarray:
    """Zero-mean Gaussian noise of std ``axial_sigma(z)`` on every valid pixel (0 stays 0)."""
    noise = rng.standard_normal(depth.shape, dtype=np.float32) * axial_sigma(depth, config).astype(np.float32)
    return np.where(depth > 0, depth + noise, 0.0).astype(np.float32)


def lateral_shift(depth: np.ndarray, rng: np.random.Generator, config: DepthNoiseConfig) -> np.ndarray:
    """Each pixel reads the depth at its own Gaussian sub-pixel offset (bilinear remap).

    Samples that mix in a hole (0) are holes: a sensor does not average with nothing.
    """
    h, w = depth.shape
    shifts = rng.standard_normal((2, h, w), dtype=np.float32) * np.float32(config.lateral_sigma_px)
    map_x = shifts[0] + np.arange(w, dtype=np.float32)[None, :]
    map_y = shifts[1] + np.arange(h, dtype=np.float32)[:, None]
    depth = depth.astype(np.float32)
    shifted = cv2.remap(depth, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    valid = cv2.remap((depth > 0).astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.where(valid > 0.999, shifted, 0.0).astype(np.float32)


def quantise_disparity(depth: np.ndarray, focal_px: float, config: DepthNoiseConfig) -> np.ndarray:
    """Depth through disparity ``d = f B / z`` rounded to ``disparity_step_px``, and back."""
    valid = depth > 0
    disparity = np.where(valid, focal_px * config.baseline / np.where(valid, depth, 1.0), 0.0)
    steps = np.round(disparity / config.disparity_step_px) * config.disparity_step_px
    ok = valid & (steps > 0)
    return np.where(ok, focal_px * config.baseline / np.where(ok, steps, 1.0), 0.0).astype(np.float32)


def discontinuity_holes(depth: np.ndarray, config: DepthNoiseConfig) -> np.ndarray:
    """(H, W) bool: pixels whose 3x3 neighbourhood spans more than ``jump_threshold`` of depth."""
    kernel = np.ones((3, 3), np.uint8)
    depth = depth.astype(np.float32)
    return (cv2.dilate(depth, kernel) - cv2.erode(depth, kernel)) > config.jump_threshold


def dark_holes(rgb: np.ndarray, config: DepthNoiseConfig) -> np.ndarray:
    """(H, W) bool: surfaces too dark to return the projected light (grey < ``dark_threshold``)."""
    return cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY) < config.dark_threshold


def incidence_angle(depth: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """(H, W) radians between the surface normal (from depth gradients) and the viewing ray."""
    h, w = depth.shape
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    rx = ((np.arange(w, dtype=np.float32) - cx) / fx)[None, :]
    ry = ((np.arange(h, dtype=np.float32) - cy) / fy)[:, None]
    z = depth.astype(np.float32)
    x, y = rx * z, ry * z
    # Tangents along image columns (u) and rows (v); their cross product is the normal.
    xu, yu, zu = (np.gradient(c, axis=1) for c in (x, y, z))
    xv, yv, zv = (np.gradient(c, axis=0) for c in (x, y, z))
    nx, ny, nz = yu * zv - zu * yv, zu * xv - xu * zv, xu * yv - yu * xv
    dot = np.abs(nx * rx + ny * ry + nz)
    norm = np.sqrt((nx * nx + ny * ny + nz * nz) * (rx * rx + ry * ry + 1.0)) + 1e-20
    return np.arccos(np.clip(dot / norm, 0.0, 1.0))


def grazing_holes(
    depth: np.ndarray, intrinsics: np.ndarray, rng: np.random.Generator, config: DepthNoiseConfig
) -> np.ndarray:
    """(H, W) bool: dropped with probability rising linearly from 0 at ``grazing_start_deg``
    to 1 at ``grazing_end_deg`` of incidence."""
    angle = np.degrees(incidence_angle(depth, intrinsics))
    p = np.clip((angle - config.grazing_start_deg) / (config.grazing_end_deg - config.grazing_start_deg), 0.0, 1.0)
    return rng.random(depth.shape, dtype=np.float32) < p


def noisy_depth(
    depth: np.ndarray,
    rgb: np.ndarray,
    intrinsics: np.ndarray,
    rng: np.random.Generator,
    config: DepthNoiseConfig,
) -> np.ndarray:
    """The sensor's depth from the true ``depth`` (m, 0 = none): lateral shift, axial noise,
    disparity quantisation, then holes (found on the true depth and colour) and range limits."""
    holes = discontinuity_holes(depth, config) | dark_holes(rgb, config) | grazing_holes(depth, intrinsics, rng, config)
    out = lateral_shift(depth, rng, config)
    out = add_axial_noise(out, rng, config)
    out = quantise_disparity(out, float(intrinsics[0, 0]), config)
    out[holes | (out < config.min_range) | (out > config.max_range)] = 0.0
    return out
