"""Saving and loading ``learned-rgbd`` checkpoints (plain dicts, ``torch.load(weights_only=True)``).

The fields every learned translator's checkpoint holds (:mod:`.checkpoint`: the
architecture, the input size, fp16 weights, relation temperatures, thresholds, the On
geometry check, JSON-like metadata) and here the identity calibration, under its own
format tag, so neither translator can load the other's file by mistake.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from nesy_maniskill.perception.learned.checkpoint import (
    TranslatorCheckpoint,
    read_translator_checkpoint,
    write_translator_checkpoint,
)
from nesy_maniskill.perception.learned.sensor_model import SensorRelationNet

FORMAT = "nesy-maniskill-learned-rgbd"
VERSION = 1


@dataclass(frozen=True)
class IdentityCalibration:
    """Platt scaling of the assignment score: ``q = sigmoid(a * logit(score) + b)``
    (Platt, 1999), fitted on validation to "the query really is this object"; objects
    with ``q < min_confidence`` are unseen. ``priors``: each relation's rate of truth in
    the training data (by relation name), what an atom about a misnamed object is worth."""

    a: float = 1.0
    b: float = 0.0
    min_confidence: float = 0.5
    priors: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in [0, 1], got {self.min_confidence}")
        bad = {k: v for k, v in self.priors.items() if not 0.0 <= v <= 1.0}
        if bad:
            raise ValueError(f"priors must lie in [0, 1], got {bad}")

    def prior(self, relation: str) -> float:
        return float(self.priors.get(relation, 0.5))

    def to_dict(self) -> dict:
        return {"a": self.a, "b": self.b, "min_confidence": self.min_confidence, "priors": dict(self.priors)}


@dataclass(frozen=True, eq=False)
class SensorCheckpoint(TranslatorCheckpoint):
    """A loaded ``learned-rgbd`` checkpoint: a
    :class:`~nesy_maniskill.perception.learned.sensor_model.SensorRelationNet` (fp32, eval),
    the shared settings and the identity calibration."""

    identity: IdentityCalibration = IdentityCalibration()


def save_sensor_checkpoint(path: str | Path, checkpoint: SensorCheckpoint) -> Path:
    """Write ``checkpoint`` to ``path`` (atomically, parents created)."""
    return write_translator_checkpoint(path, FORMAT, VERSION, checkpoint, identity=checkpoint.identity.to_dict())


def load_sensor_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> SensorCheckpoint:
    """Read a file written by :func:`save_sensor_checkpoint`; anything else raises
    :class:`~nesy_maniskill.learning.checkpoint.CheckpointError`."""
    return read_translator_checkpoint(path, FORMAT, VERSION, SensorCheckpoint, SensorRelationNet, device,
                                      identity=lambda d: IdentityCalibration(**d))
