"""Saving and loading ``learned-rgbd`` checkpoints (plain dicts, ``torch.load(weights_only=True)``).

As :mod:`.checkpoint` for ``learned``: a format tag, the architecture, the input size, fp16
weights, the post-hoc settings fitted on validation (relation temperatures, thresholds,
the On geometry check, and here the identity calibration) and JSON-like metadata. Its own
format tag, so neither translator can load the other's file by mistake.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from nesy_maniskill.perception.learned.checkpoint import (
    load_weights,
    read_checkpoint,
    read_translator_fields,
    translator_fields,
    write_checkpoint,
)
from nesy_maniskill.perception.learned.sensor_model import SensorRelationNet
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.thresholds import OnGeometry, Thresholds

FORMAT = "nesy-maniskill-learned-rgbd"
VERSION = 1
_KEYS = ("format", "version", "model_config", "image_size", "state_dict", "thresholds",
         "calibrator", "identity", "on_geometry", "metadata")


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
class SensorCheckpoint:
    """A loaded ``learned-rgbd`` checkpoint: the network (fp32, eval) and its settings."""

    model: SensorRelationNet
    image_size: int
    thresholds: Thresholds | None = None
    calibrator: Calibrator | None = None
    identity: IdentityCalibration = IdentityCalibration()
    on_geometry: OnGeometry = OnGeometry()
    metadata: dict[str, Any] = field(default_factory=dict)


def save_sensor_checkpoint(path: str | Path, checkpoint: SensorCheckpoint) -> Path:
    """Write ``checkpoint`` to ``path`` (atomically, parents created)."""
    return write_checkpoint(path, {"format": FORMAT, "version": VERSION, **translator_fields(checkpoint),
                                   "identity": checkpoint.identity.to_dict()})


def load_sensor_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> SensorCheckpoint:
    """Read a file written by :func:`save_sensor_checkpoint`; anything else raises
    :class:`~nesy_maniskill.perception.learned.checkpoint.CheckpointError`."""
    data = read_checkpoint(path, FORMAT, VERSION, _KEYS)
    config, image_size, thresholds, calibrator, on_geometry, identity = read_translator_fields(
        data, path, lambda: IdentityCalibration(**data["identity"]))
    model = SensorRelationNet(config)
    load_weights(model, data["state_dict"], path)
    model.to(device).eval()
    return SensorCheckpoint(model, image_size, thresholds, calibrator, identity, on_geometry,
                            dict(data["metadata"]))
