"""Saving and loading the learned translators' checkpoints (``learned`` and ``learned-rgbd``).

Both kinds are :mod:`nesy_maniskill.learning.checkpoint` files (plain dicts that
``torch.load(weights_only=True)`` reads, no pickled classes) holding the same fields: the
format tag and version, the architecture (``model_config``), the input resolution, the
weights in fp16 (half the size; the network runs in fp32 after loading), the post-hoc
decision settings fitted on validation (per-relation thresholds, the temperature
calibrator, the On geometry check) and JSON-like metadata (training settings, data set,
history, test metrics). :class:`TranslatorCheckpoint` is that content loaded, and
:func:`write_translator_checkpoint` / :func:`read_translator_checkpoint` write and read
it for either kind, which adds its own fields (``learned-rgbd``: the identity
calibration, :mod:`.sensor_checkpoint`) under its own format tag, so neither translator
loads the other's file by mistake. Anything unusable raises
:class:`~nesy_maniskill.learning.checkpoint.CheckpointError` saying what is wrong.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import torch
from torch import nn

from nesy_maniskill.learning.checkpoint import (
    CheckpointError,
    half_weights,
    load_weights,
    read_checkpoint,
    write_checkpoint,
)
from nesy_maniskill.perception.learned.config import ModelConfig
from nesy_maniskill.perception.learned.model import RelationNet
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.thresholds import OnGeometry, Thresholds

FORMAT = "nesy-maniskill-learned-translator"
VERSION = 1
TRANSLATOR_KEYS = ("format", "version", "model_config", "image_size", "state_dict", "thresholds",
                   "calibrator", "on_geometry", "metadata")
"""The keys every learned translator's checkpoint holds."""


@dataclass(frozen=True, eq=False)
class TranslatorCheckpoint:
    """A loaded learned-translator checkpoint: the network (fp32, eval mode), its input
    size and its decision settings; each kind extends it with its own fields."""

    model: nn.Module
    image_size: int
    thresholds: Thresholds | None = None
    calibrator: Calibrator | None = None
    on_geometry: OnGeometry = OnGeometry()
    metadata: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Checkpoint(TranslatorCheckpoint):
    """A loaded ``learned`` checkpoint (``model`` is a
    :class:`~nesy_maniskill.perception.learned.model.RelationNet`)."""


C = TypeVar("C", bound=TranslatorCheckpoint)


def write_translator_checkpoint(path: str | Path, fmt: str, version: int, checkpoint: TranslatorCheckpoint,
                                **own: Any) -> Path:
    """Write ``checkpoint`` as a ``fmt`` file of ``version`` (atomically, parents created),
    with a kind's ``own`` fields (plain data) after the shared ones."""
    return write_checkpoint(path, {
        "format": fmt,
        "version": version,
        "model_config": checkpoint.model.config.to_dict(),
        "image_size": int(checkpoint.image_size),
        "state_dict": half_weights(checkpoint.model),
        "thresholds": None if checkpoint.thresholds is None else checkpoint.thresholds.to_dict(),
        "calibrator": None if checkpoint.calibrator is None else checkpoint.calibrator.to_dict(),
        "on_geometry": checkpoint.on_geometry.to_dict(),
        "metadata": checkpoint.metadata,
        **own,
    })


def read_translator_checkpoint(path: str | Path, fmt: str, version: int, kind: type[C],
                               network: Callable[[ModelConfig], nn.Module], device: str | torch.device = "cpu",
                               **own: Callable[[Any], Any]) -> C:
    """Read a :func:`write_translator_checkpoint` file of ``fmt`` and ``version`` into
    ``kind``: the network built by ``network`` from the stored architecture, on
    ``device``, and each of a kind's ``own`` fields parsed from its stored value by the
    given function. Any invalid setting raises :class:`CheckpointError`."""
    data = read_checkpoint(path, fmt, version, TRANSLATOR_KEYS + tuple(own))
    try:
        config = ModelConfig.from_dict(dict(data["model_config"]))
        settings = {
            "image_size": int(data["image_size"]),
            "thresholds": None if data["thresholds"] is None else Thresholds.from_dict(data["thresholds"]),
            "calibrator": None if data["calibrator"] is None else Calibrator.from_dict(data["calibrator"]),
            "on_geometry": OnGeometry(**data["on_geometry"]),
            **{name: parse(data[name]) for name, parse in own.items()},
        }
    except (TypeError, ValueError, KeyError) as e:
        raise CheckpointError(f"{path} has invalid settings: {e}") from None
    model = network(config)
    load_weights(model, data["state_dict"], path)
    model.to(device).eval()
    return kind(model=model, metadata=dict(data["metadata"]), **settings)


def save_checkpoint(path: str | Path, checkpoint: Checkpoint) -> Path:
    """Write the ``learned`` ``checkpoint`` to ``path`` (parents created); returns the path."""
    return write_translator_checkpoint(path, FORMAT, VERSION, checkpoint)


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint` (see the module docstring)."""
    return read_translator_checkpoint(path, FORMAT, VERSION, Checkpoint, RelationNet, device)
