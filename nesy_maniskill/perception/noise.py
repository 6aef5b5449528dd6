"""Sensor noise added to rendered images before any translator sees them.

Rendered depth is exact to the millimetre, which no real depth camera is; without
noise the geometric translator would look better than it could on a robot. The model
is deliberately simple and stated in sensor terms:

* RGB: i.i.d. Gaussian noise of ``rgb_std`` intensity levels per channel, clipped to
  [0, 255] (only translators that read colour are affected).
* Depth: i.i.d. Gaussian noise of ``depth_std`` metres on every valid pixel, then a
  random ``depth_dropout`` fraction of pixels set to 0 (no return), as stereo and
  time-of-flight sensors drop pixels at grazing angles and on dark surfaces.

The segmentation is left exact: it stands for a tracked instance segmenter. This is
the perception side's stand-in for a sensor when the env renders ideal images; the
env's own sensor models (``sensor="noisy"``, ``"stereo"``) are the realistic ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.sensing import SensorFrame

FrameT = TypeVar("FrameT", PerceptionFrame, SensorFrame)


@dataclass(frozen=True)
class SensorNoise:
    rgb_std: float = 0.0
    depth_std: float = 0.0
    depth_dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rgb_std", "depth_std"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not isinstance(self.depth_dropout, int | float) or not 0.0 <= self.depth_dropout < 1.0:
            raise ValueError(f"depth_dropout must lie in [0, 1), got {self.depth_dropout!r}")

    @property
    def is_zero(self) -> bool:
        return self.rgb_std == 0 and self.depth_std == 0 and self.depth_dropout == 0

    def apply(self, frame: FrameT, rng: np.random.Generator) -> FrameT:
        """The frame with noisy images (the input frame is not changed)."""
        if self.is_zero:
            return frame
        rgb, depth = frame.rgb, frame.depth
        if self.rgb_std > 0:
            noisy = rgb.astype(np.float32) + rng.normal(0.0, self.rgb_std, rgb.shape)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        if self.depth_std > 0 or self.depth_dropout > 0:
            valid = depth > 0
            depth = depth.copy()
            if self.depth_std > 0:
                depth[valid] += rng.normal(0.0, self.depth_std, int(valid.sum())).astype(np.float32)
                depth[valid & (depth <= 0)] = 0.0
            if self.depth_dropout > 0:
                depth[rng.random(depth.shape) < self.depth_dropout] = 0.0
        return frame.with_images(rgb=rgb, depth=depth)


CAMERA_NOISE = SensorNoise(rgb_std=2.0, depth_std=0.002, depth_dropout=0.01)
"""The default noise of perception: about a consumer RGB-D camera's at arm's length."""
