"""What the learned translators (``learned``, ``learned-rgbd``) share: a network and the
post-hoc settings its checkpoint holds.

Both load a :class:`~nesy_maniskill.perception.learned.checkpoint.TranslatorCheckpoint`
named by their config (the shipped one when it names none), can be built around one in
memory (how training evaluates itself), read the RGB image at the checkpoint's input
size, and finish a belief the same way: the relation temperatures, then the On geometry
check (:func:`postprocess`), each of which the config may switch off. Each kind adds
what its checkpoint holds beyond that (``learned-rgbd``: the identity calibration).
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np
import torch

from nesy_maniskill.perception.base import Translator
from nesy_maniskill.perception.learned.checkpoint import TranslatorCheckpoint
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.thresholds import OnGeometry, validate_on


@dataclass(frozen=True)
class CheckpointConfig:
    """The settings every learned translator takes.

    ``checkpoint``: a file its trainer wrote (empty: the shipped one, ``DEFAULT_CHECKPOINT``
    of each kind); ``device``: where the network runs; ``calibrate`` / ``validate_on``:
    apply the checkpoint's relation temperatures and the On geometry check.
    """

    DEFAULT_CHECKPOINT: ClassVar[Path]

    checkpoint: str = ""
    device: str = "cpu"
    calibrate: bool = True
    validate_on: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.checkpoint, str | Path):
            raise ValueError(f"checkpoint must be a path, got {self.checkpoint!r}")
        object.__setattr__(self, "checkpoint", str(self.checkpoint))
        for name in ("calibrate", "validate_on"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        try:
            torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ValueError(f"device must be a torch device such as 'cpu' or 'cuda', got {self.device!r}") from None

    @property
    def checkpoint_path(self) -> Path:
        return Path(self.checkpoint) if self.checkpoint else self.DEFAULT_CHECKPOINT


def postprocess(
    raw: ProbabilisticSymbolicState,
    calibrator: Calibrator | None,
    on_geometry: OnGeometry | None,
) -> ProbabilisticSymbolicState:
    """Calibrate, then veto geometrically impossible On atoms (``None`` skips a step)."""
    belief = raw if calibrator is None else calibrator.apply(raw)
    return belief if on_geometry is None else validate_on(belief, on_geometry)


class CheckpointTranslator(Translator):
    """A translator around a trained network and its checkpoint's settings (module doc)."""

    #: The config the registry builds it with (and the default of :meth:`from_checkpoint`).
    config_type: ClassVar[type[CheckpointConfig]]
    #: The ``nesy-maniskill`` command that trains its checkpoints (named when one is missing).
    train_command: ClassVar[str]

    def __init__(self, config: CheckpointConfig | None = None) -> None:
        config = self.config_type() if config is None else config
        path = config.checkpoint_path
        if not path.is_file():
            where = "the shipped checkpoint" if not config.checkpoint else "checkpoint"
            raise FileNotFoundError(
                f"{where} {path} does not exist; train one with `nesy-maniskill {self.train_command}` "
                "and pass checkpoint=PATH"
            )
        self.config = config
        self.use(self.load_checkpoint(path, config.device))

    @staticmethod
    @abstractmethod
    def load_checkpoint(path: Path, device: str) -> TranslatorCheckpoint:
        """Read this kind's checkpoint file."""

    @classmethod
    def from_checkpoint(cls, checkpoint: TranslatorCheckpoint, config: CheckpointConfig | None = None) -> Any:
        """A translator around an in-memory checkpoint (how training evaluates itself)."""
        self = cls.__new__(cls)
        self.config = cls.config_type() if config is None else config
        self.use(checkpoint)
        return self

    def use(self, checkpoint: TranslatorCheckpoint) -> None:
        """Switch to ``checkpoint`` (its network and post-hoc settings)."""
        self.checkpoint = checkpoint
        self.model = checkpoint.model.eval()
        self.device = next(self.model.parameters()).device
        self.calibrator = checkpoint.calibrator if self.config.calibrate else None
        self.on_geometry = checkpoint.on_geometry if self.config.validate_on else None

    def translate(self, frame: Any) -> ProbabilisticSymbolicState:
        return postprocess(self.translate_raw(frame), self.calibrator, self.on_geometry)

    @abstractmethod
    def translate_raw(self, frame: Any) -> ProbabilisticSymbolicState:
        """The network's belief, before the relation temperatures and the On check."""

    def image_tensor(self, rgb: np.ndarray) -> torch.Tensor:
        """``rgb`` (H, W, 3 uint8) as the network's (1, 3, S, S) input on its device, at
        the checkpoint's input size ``S``."""
        size = self.checkpoint.image_size
        if rgb.shape[:2] != (size, size):
            rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
        return torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1)))[None].to(self.device)
