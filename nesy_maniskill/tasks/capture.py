"""What one camera delivered at one moment: :class:`CameraCapture`.

The env renders on demand (:meth:`NeSyStackEnv.capture`) and skills render at their own
viewpoints (``look_closer``), so a rendered view travels from the simulator through the
skills and the runner to perception. It travels as this one typed, unbatched value in SI
units, not as ManiSkill's batched tensors in a dict, so every hop can check what it got.
``segmentation`` is the simulator's instance map: it is kept for labels and for the
privileged translators; sensor-only perception must not read it. ``robot`` is the
robot's proprioception at the moment of the view (joint state and its posed surface),
which sensor-only perception uses to mask the arm out. ``sensor`` is the sensor model that
delivered the images (:mod:`nesy_maniskill.tasks.sensors`): perception reads from it
whether they are exact renders, which get its stand-in noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from nesy_maniskill.tasks.sensors import SensorModel

SCENE_CAMERA = "base_camera"
WRIST_CAMERA = "hand_camera"
HUMAN_CAMERA = "render_camera"
"""The cameras' uids, defined here once (without ManiSkill, so perception can name them
cheaply): the env builds them, everyone else names them."""


@dataclass(frozen=True, eq=False)
class CameraCapture:
    """One camera view, unbatched: ``depth`` is z-depth in metres (0 where the sensor gave
    nothing), ``cam2world`` maps OpenCV camera coordinates to the world frame."""

    camera: str
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres
    segmentation: np.ndarray  # (H, W) int32 simulator ids (labels and privileged use only)
    intrinsics: np.ndarray  # (3, 3)
    cam2world: np.ndarray  # (4, 4)
    robot: RobotBody | None = None  # the robot's body when the view was taken
    sensor: SensorModel = field(kw_only=True)  # the sensor model that delivered the images

    @classmethod
    def from_sensor_data(
        cls, camera: str, data: Mapping[str, Any], robot: RobotBody | None = None, *, sensor: SensorModel
    ) -> CameraCapture:
        """From ManiSkill's batched ``get_obs`` + ``get_params`` of one camera (batch size 1):
        ``rgb`` uint8, ``depth`` int16 mm, ``segmentation`` int16, ``intrinsic_cv`` and
        ``extrinsic_cv`` (world -> OpenCV camera, 3x4)."""
        missing = [k for k in ("rgb", "depth", "segmentation", "intrinsic_cv", "extrinsic_cv") if k not in data]
        if missing:
            raise ValueError(f"capture of {camera!r} lacks {missing}; got {sorted(data)}")

        def first(key: str) -> np.ndarray:
            value = data[key]
            value = value.cpu().numpy() if hasattr(value, "cpu") else np.asarray(value)
            return value[0]

        extrinsic = np.vstack([first("extrinsic_cv").astype(np.float64), [0.0, 0.0, 0.0, 1.0]])
        return cls(
            camera=camera,
            rgb=first("rgb").astype(np.uint8, copy=False),
            depth=first("depth")[..., 0].astype(np.float32) / 1000.0,
            segmentation=first("segmentation")[..., 0].astype(np.int32),
            intrinsics=first("intrinsic_cv").astype(np.float64),
            cam2world=np.linalg.inv(extrinsic),
            robot=robot,
            sensor=sensor,
        )


@dataclass(frozen=True, eq=False)
class RobotBody:
    """What the robot knows of itself at one moment: its joint positions and, posed by its
    own forward kinematics, points on its collision surface (world frame, metres).

    Perception masks the arm out of a depth image with these points; they come from the
    robot's model and joint encoders (what a real robot has), not from the simulator's
    view of the scene. ``spacing`` is the points' typical distance on the surface, so a
    mask radius a little above it covers every face.
    """

    qpos: np.ndarray  # (J,) joint positions
    points: np.ndarray  # (N, 3) world-frame surface points
    spacing: float

    def __post_init__(self) -> None:
        qpos = np.asarray(self.qpos, dtype=np.float64).reshape(-1)
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"robot surface points must be (N, 3), got {points.shape}")
        if not self.spacing > 0:
            raise ValueError(f"spacing must be > 0, got {self.spacing!r}")
        object.__setattr__(self, "qpos", qpos)
        object.__setattr__(self, "points", points)
