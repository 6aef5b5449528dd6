"""Simulated sensors of the stacking envs: what a real camera would deliver instead of a
perfect render (``NeSyStackEnv(sensor=...)``), and per-episode domain randomization.

- ``ideal``: the renderer's colour and depth as they are.
- ``noisy``: depth and colour through the noise models of :mod:`.depth_noise` and
  :mod:`.rgb_noise` (numpy/OpenCV, a few ms per frame).
- ``stereo``: active stereo, depth matched by OpenCV from two rendered IR views lit by a
  dot-pattern projector (:mod:`.stereo`); colour through the colour-noise model.

Segmentation always stays the simulator's: it is for labels and privileged use only.
"""

from __future__ import annotations

SENSORS = ("ideal", "noisy", "stereo")


def check_sensor(sensor: str) -> str:
    """``sensor`` if it names a sensor model, else a one-line error naming the valid ones."""
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}; valid choices: {list(SENSORS)}")
    return sensor
