"""The ``noisy`` sensor: a rendered view through the depth- and colour-noise models."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from nesy_maniskill.tasks.capture import CameraCapture
from nesy_maniskill.tasks.sensors.depth_noise import DepthNoiseConfig, noisy_depth
from nesy_maniskill.tasks.sensors.rgb_noise import RGBNoiseConfig, noisy_rgb


@dataclass(frozen=True)
class NoisySensorConfig:
    """The depth model (:mod:`.depth_noise`) and the colour model (:mod:`.rgb_noise`)."""

    depth: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    rgb: RGBNoiseConfig = field(default_factory=RGBNoiseConfig)


def noisy_capture(
    capture: CameraCapture, rng: np.random.Generator, config: NoisySensorConfig | None = None
) -> CameraCapture:
    """``capture`` as the noisy sensor sees it: new rgb and depth, the rest (calibration, the
    simulator's segmentation for labels, the robot's body) as rendered. Dark-surface holes
    are decided on the true colour, before the colour camera's own noise."""
    config = config or NoisySensorConfig()
    depth = noisy_depth(capture.depth, capture.rgb, capture.intrinsics, rng, config.depth)
    return replace(capture, rgb=noisy_rgb(capture.rgb, rng, config.rgb), depth=depth)
