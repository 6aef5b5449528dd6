"""Simulated sensors of the stacking envs: what a real camera would deliver instead of a
perfect render (``NeSyStackEnv(sensor=...)``), and per-episode domain randomization.

Sensor models are registered by name, like policies and translators
(:mod:`nesy_maniskill.plugins`); the built-in ones are in :mod:`.models`:

- ``ideal``: the renderer's colour and depth as they are.
- ``noisy``: depth and colour through the noise models of :mod:`.depth_noise` and
  :mod:`.rgb_noise` (numpy/OpenCV, a few ms per frame).
- ``stereo``: active stereo, depth matched by OpenCV from two rendered IR views lit by a
  dot-pattern projector (:mod:`.stereo`); colour through the colour-noise model.

A model says what it does to a view and whether its images are exact renders
(:attr:`SensorModel.exact`), on which perception adds its stand-in noise
(:mod:`nesy_maniskill.perception.noise`): every capture names the model that delivered it,
so perception learns this from what it is handed and never asks the env. Segmentation
always stays the simulator's: it is for labels and privileged use only.

This module imports no ManiSkill, so protocols can name the models cheaply.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from nesy_maniskill.plugins import Registry, check_name

if TYPE_CHECKING:
    import numpy as np

    from nesy_maniskill.tasks.capture import CameraCapture

ENTRY_POINT_GROUP = "nesy_maniskill.sensors"
DEFAULT_SENSOR = "ideal"
"""The sensor model of an env, a protocol or a dataset that names none."""


class SensorModel:
    """One way a camera turns the rendered scene into images.

    ``name`` and ``description`` are set by :func:`register_sensor`. ``exact``: the model
    delivers the renderer's images as they are, so perception must add its stand-in noise
    (a real sensor model brings its own errors, and none are added twice)."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    exact: ClassVar[bool] = False

    def setup(self, env: Any) -> None:
        """Build what the model needs in ``env``'s scene, once its cameras exist."""

    def sense(self, env: Any, capture: CameraCapture, rng: np.random.Generator) -> CameraCapture:
        """``capture`` as this sensor delivers it, its randomness drawn from ``rng``."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<sensor model {self.name!r}>"


_REGISTRY: Registry[SensorModel] = Registry(
    "sensor", ENTRY_POINT_GROUP, "register_sensor", builtins=("nesy_maniskill.tasks.sensors.models",)
)

S = TypeVar("S", bound=type[SensorModel])


def register_sensor(name: str, description: str = "", replace: bool = False) -> Callable[[S], S]:
    """Decorator of a :class:`SensorModel` subclass: registers one instance as ``name``."""
    check_name("sensor", name)

    def register(cls: S) -> S:
        if not (isinstance(cls, type) and issubclass(cls, SensorModel)):
            raise TypeError(f"sensor {name!r} must be a SensorModel subclass, got {cls!r}")
        cls.name, cls.description = name, description
        _REGISTRY.add(name, cls(), replace=replace)
        return cls

    return register


def sensor_model(name: str) -> SensorModel:
    """The registered model ``name``; an unknown name raises ``ValueError`` naming the valid ones."""
    return _REGISTRY.get(name)


def available_sensors() -> list[str]:
    """Every registered sensor model's name."""
    return _REGISTRY.names()
