"""What a sensor-only translator sees: :class:`SensorFrame`.

A real robot has colour images, depth from its sensor, the cameras' calibration, its
own joint state and geometry, and a catalogue of the objects it may meet. A
:class:`SensorFrame` holds exactly that and nothing more: no segmentation, no object
poses, no env handle. It has no field for them, so a frame cannot be built with them
(``SensorFrame(..., segmentation=...)`` raises ``TypeError``), and a translator that
declares ``privileged = False`` is handed only this.

The catalogue lists the episode's objects in ``object_names`` order (what the robot is
told it will meet: each object's shape, size and colour); which pixels belong to
which of them is the translator's to find out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from nesy_maniskill.tasks.capture import SCENE_CAMERA, CameraCapture, RobotBody
from nesy_maniskill.tasks.objects import ObjectSpec

__all__ = ["SensorFrame", "sensor_frame"]


@dataclass(frozen=True, eq=False)
class SensorFrame:
    """One camera view as the robot's own sensors give it, unbatched, in SI units.

    ``depth`` is z-depth in metres (0 where the sensor gave nothing); ``cam2world`` maps
    OpenCV camera coordinates to the world (the camera's calibration); ``robot`` is the
    robot's joint state and posed surface; ``catalogue[k]`` describes ``object_names[k]``.
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres
    intrinsics: np.ndarray  # (3, 3)
    cam2world: np.ndarray  # (4, 4)
    object_names: tuple[str, ...]
    catalogue: tuple[ObjectSpec, ...]
    robot: RobotBody
    camera: str = SCENE_CAMERA

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb)
        depth = np.asarray(self.depth, dtype=np.float32)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
        if depth.shape != rgb.shape[:2]:
            raise ValueError(f"depth {depth.shape} must match rgb {rgb.shape[:2]}")
        k = np.asarray(self.intrinsics, dtype=np.float64)
        t = np.asarray(self.cam2world, dtype=np.float64)
        if k.shape != (3, 3) or t.shape != (4, 4):
            raise ValueError(f"intrinsics must be 3x3 and cam2world 4x4, got {k.shape}, {t.shape}")
        names = tuple(str(n) for n in self.object_names)
        catalogue = tuple(self.catalogue)
        if len(names) != len(catalogue) or not all(isinstance(c, ObjectSpec) for c in catalogue):
            raise ValueError(
                f"catalogue must hold one ObjectSpec per object: {len(names)} names, {len(catalogue)} entries"
            )
        if not isinstance(self.robot, RobotBody):
            raise TypeError(f"robot must be a RobotBody, got {type(self.robot).__name__}")
        for name, value in (("rgb", rgb), ("depth", depth), ("intrinsics", k), ("cam2world", t)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "object_names", names)
        object.__setattr__(self, "catalogue", catalogue)

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape  # type: ignore[return-value]

    @property
    def world2cam(self) -> np.ndarray:
        return np.linalg.inv(self.cam2world)

    def spec(self, name: str) -> ObjectSpec:
        """The catalogue entry of one of the frame's objects."""
        return self.catalogue[self.object_names.index(name)]

    def with_images(self, rgb: np.ndarray | None = None, depth: np.ndarray | None = None) -> SensorFrame:
        """A copy with replaced images (how sensor noise is applied)."""
        return replace(
            self, rgb=self.rgb if rgb is None else rgb, depth=self.depth if depth is None else depth
        )

    @classmethod
    def from_capture(
        cls,
        capture: CameraCapture,
        object_names: Sequence[str],
        catalogue: Sequence[ObjectSpec],
    ) -> SensorFrame:
        """The sensor part of one capture: its images, calibration and the robot's body at
        that moment; its segmentation is dropped here, the one place a capture becomes
        sensor-only."""
        if capture.robot is None:
            raise ValueError(
                f"capture of {capture.camera!r} has no robot body; take it with NeSyStackEnv.capture()"
            )
        return cls(
            rgb=capture.rgb,
            depth=capture.depth,
            intrinsics=capture.intrinsics,
            cam2world=capture.cam2world,
            object_names=tuple(object_names),
            catalogue=tuple(catalogue),
            robot=capture.robot,
            camera=capture.camera,
        )


def sensor_frame(env, capture: CameraCapture) -> SensorFrame:
    """The :class:`SensorFrame` of a capture of a NeSy stacking env, with the episode's catalogue."""
    base = env.unwrapped
    return SensorFrame.from_capture(capture, base.object_names, base.catalogue())
