"""What a translator sees (:class:`PerceptionFrame`) and what it must do (:class:`Translator`).

A translator turns one camera view into a :class:`ProbabilisticSymbolicState`. The frame
holds only what a real robot's sensor stack would give it: an RGB image, metric depth,
an instance segmentation whose ids are tracked to the object names, and the camera's
calibration. Translators that cheat on purpose (``oracle``, ``noisy``: upper bounds and
controlled-noise baselines) say so with ``reads_simulator = True`` and are handed the
env as well; every other translator gets a frame without it, so it *cannot* cheat.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState
from nesy_maniskill.tasks.capture import SCENE_CAMERA, WRIST_CAMERA, CameraCapture

__all__ = ["SCENE_CAMERA", "WRIST_CAMERA", "PerceptionFrame", "Translator", "capture_frame", "require_env"]


@dataclass(frozen=True, eq=False)
class PerceptionFrame:
    """One camera view, unbatched, in SI units.

    ``depth`` is the z-depth along the optical axis in metres (0 where the sensor gave
    nothing); ``cam2world`` maps OpenCV camera coordinates (x right, y down, z forward)
    to the world frame; ``seg_ids[k]`` is the segmentation id of ``object_names[k]``.
    ``env`` is set only for translators with ``reads_simulator`` (see module docstring).
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres
    segmentation: np.ndarray  # (H, W) int32
    intrinsics: np.ndarray  # (3, 3)
    cam2world: np.ndarray  # (4, 4)
    object_names: tuple[str, ...]
    seg_ids: tuple[int, ...]
    camera: str = SCENE_CAMERA
    env: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb)
        depth = np.asarray(self.depth, dtype=np.float32)
        seg = np.asarray(self.segmentation).astype(np.int32, copy=False)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
        if depth.shape != rgb.shape[:2] or seg.shape != rgb.shape[:2]:
            raise ValueError(
                f"depth {depth.shape} and segmentation {seg.shape} must match rgb {rgb.shape[:2]}"
            )
        k = np.asarray(self.intrinsics, dtype=np.float64)
        t = np.asarray(self.cam2world, dtype=np.float64)
        if k.shape != (3, 3) or t.shape != (4, 4):
            raise ValueError(f"intrinsics must be 3x3 and cam2world 4x4, got {k.shape}, {t.shape}")
        if len(self.object_names) != len(self.seg_ids):
            raise ValueError(
                f"{len(self.object_names)} object names but {len(self.seg_ids)} segmentation ids"
            )
        for name, value in (
            ("rgb", rgb),
            ("depth", depth),
            ("segmentation", seg),
            ("intrinsics", k),
            ("cam2world", t),
        ):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "object_names", tuple(str(n) for n in self.object_names))
        object.__setattr__(self, "seg_ids", tuple(int(i) for i in self.seg_ids))

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape  # type: ignore[return-value]

    @property
    def world2cam(self) -> np.ndarray:
        return np.linalg.inv(self.cam2world)

    def with_images(self, rgb: np.ndarray | None = None, depth: np.ndarray | None = None) -> PerceptionFrame:
        """A copy with replaced images (how sensor noise is applied)."""
        return replace(
            self, rgb=self.rgb if rgb is None else rgb, depth=self.depth if depth is None else depth
        )

    @classmethod
    def from_capture(
        cls,
        capture: CameraCapture,
        object_names: Sequence[str],
        seg_ids: Mapping[str, int],
        env: Any = None,
    ) -> PerceptionFrame:
        """The frame of one camera view (``NeSyStackEnv.capture()``'s, or a skill's), with
        the segmentation ids tracked to ``object_names``."""
        unknown = [n for n in object_names if n not in seg_ids]
        if unknown:
            raise ValueError(f"no segmentation id for objects {unknown}")
        return cls(
            rgb=capture.rgb,
            depth=capture.depth,
            segmentation=capture.segmentation,
            intrinsics=capture.intrinsics,
            cam2world=capture.cam2world,
            object_names=tuple(object_names),
            seg_ids=tuple(int(seg_ids[n]) for n in object_names),
            camera=capture.camera,
            env=env,
        )


def capture_frame(env: Any, camera: str = SCENE_CAMERA, with_env: bool = False) -> PerceptionFrame:
    """Render ``camera`` of a NeSy stacking env now and wrap it as a frame.

    ``with_env`` attaches the env for simulator-reading translators only.
    """
    base = env.unwrapped
    capture = base.capture((camera,))[camera]
    return PerceptionFrame.from_capture(
        capture, base.object_names, base.object_segmentation_ids(), env=base if with_env else None
    )


class Translator(ABC):
    """Camera view in, probabilistic symbolic state over the frame's objects out.

    Every translator returns a belief over *all* of ``frame.object_names``, in that
    order; objects it could not see get uninformative probabilities and no estimate.
    """

    #: The registered name, set by :func:`~nesy_maniskill.perception.registry.register_translator`.
    name: ClassVar[str]
    #: True only for translators that read the simulator's truth (``oracle``, ``noisy``).
    reads_simulator: ClassVar[bool] = False
    #: True for every translator that takes anything from the simulator beyond what a real
    #: robot's sensors give (segmentation, poses, the env): it is handed a
    #: :class:`PerceptionFrame`, and reports print ``privileged`` beside its numbers.
    #: Sensor-only translators say ``False`` and are handed a
    #: :class:`~nesy_maniskill.perception.sensing.SensorFrame` instead.
    privileged: ClassVar[bool] = True
    #: True where the translator's output is already one symbolic state (truths 0 or 1,
    #: 0.5 for what it did not see), as the neural-symbolic baselines' executors give:
    #: ``bench perception`` then scores it as it is, without fitting a calibration or
    #: running the MRF, which that pipeline does not have.
    thresholded: bool = False

    @abstractmethod
    def translate(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        """The belief about the scene in ``frame``."""

    def reseed(self, seed: int) -> None:
        """Restart any randomness from ``seed``: the wrapper calls this on every seeded
        reset, so an episode's perceptions depend on its seed alone, not on the episodes
        the same translator saw before. Deterministic translators have nothing to restart."""
        del seed

    def __repr__(self) -> str:
        config = getattr(self, "config", None)
        return f"{type(self).__name__}({config!r})" if config is not None else type(self).__name__


def require_env(translator: Translator, frame: PerceptionFrame) -> Any:
    """The env handle of a simulator-reading translator's frame, with a clear error."""
    if frame.env is None:
        raise ValueError(
            f"translator {translator.name!r} reads the simulator and needs a frame built with "
            "the env (capture_frame(env, with_env=True) or PerceptionFrame(..., env=env))"
        )
    return frame.env.unwrapped if hasattr(frame.env, "unwrapped") else frame.env
