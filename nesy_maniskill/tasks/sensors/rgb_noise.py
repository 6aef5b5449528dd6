"""Colour-camera noise: per-frame exposure variation and signal-dependent read/shot noise.

Raw sensor noise is well described as heteroscedastic Gaussian, variance ``a * I + b``
(shot noise proportional to the signal plus signal-independent read noise; Foi, Trimeche,
Katkovnik & Egiazarian, "Practical Poissonian-Gaussian Noise Modeling and Fitting for
Single-Image Raw-Data", IEEE TIP 2008). Auto-exposure and gain differ from frame to frame;
a log-normal gain per frame models that, as colour augmentation in sim-to-real work does
(Tobin et al., "Domain Randomization for Transferring Deep Neural Networks from Simulation
to the Real World", IROS 2017).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RGBNoiseConfig:
    """Parameters of :func:`noisy_rgb` (grey values on the 0-255 scale)."""

    read_sigma: float = 2.0
    """Signal-independent std (read noise), grey values."""
    shot_gain: float = 0.04
    """Variance added per grey value of signal (shot noise): std 3.2 at 255."""
    exposure_log_sigma: float = 0.1
    """Std of the per-frame log gain: about +-10 % brightness from frame to frame."""


def exposure_gain(rng: np.random.Generator, config: RGBNoiseConfig) -> float:
    """This frame's exposure/gain multiplier, log-normal around 1."""
    return float(np.exp(rng.normal(0.0, config.exposure_log_sigma)))


def pixel_sigma(signal: np.ndarray, config: RGBNoiseConfig) -> np.ndarray:
    """Noise std at each (exposed) grey value: ``sqrt(read_sigma^2 + shot_gain * signal)``."""
    return np.sqrt(np.float32(config.read_sigma**2) + np.float32(config.shot_gain) * np.maximum(signal, 0.0))


def noisy_rgb(rgb: np.ndarray, rng: np.random.Generator, config: RGBNoiseConfig) -> np.ndarray:
    """The frame exposed with a random gain, plus per-pixel noise, rounded and clipped to uint8."""
    signal = rgb.astype(np.float32) * exposure_gain(rng, config)
    noise = rng.standard_normal(rgb.shape, dtype=np.float32) * pixel_sigma(signal, config).astype(np.float32)
    return np.clip(np.rint(signal + noise), 0, 255).astype(np.uint8)
