"""Saving and loading the baselines' checkpoints: plain dicts read with
``torch.load(weights_only=True)``.

A checkpoint holds the format tag and version, which model it is (``ltn`` or
``predinet``), its architecture (``model_config``), the weights (fp32: the models are
~0.1 MB; the input standardisation is among them, as buffers) and JSON-like metadata
(training settings, data set, timings, history, test scores). Anything else, a
truncated file, another kind of checkpoint (e.g. ``learned-rgbd``'s) or weights that do
not fit the architecture, raises :class:`CheckpointError` saying what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torch import nn

from nesy_maniskill.learning.checkpoint import (
    CheckpointError,
    load_weights,
    read_checkpoint,
    write_checkpoint,
)
from nesy_maniskill.perception.baselines.ltn_model import LTNConfig, LTNRelations
from nesy_maniskill.perception.baselines.predinet import PrediNetConfig, PrediNetRelations

FORMAT = "nesy-maniskill-baseline"
VERSION = 1
_KEYS = ("format", "version", "model", "model_config", "state_dict", "metadata")
MODELS: dict[str, tuple[type[nn.Module], type]] = {
    "ltn": (LTNRelations, LTNConfig),
    "predinet": (PrediNetRelations, PrediNetConfig),
}
"""Model kind -> (network class, its config dataclass)."""


def build_model(kind: str, **settings: Any) -> nn.Module:
    """A fresh network of ``kind`` (``ltn`` or ``predinet``) with config ``settings``."""
    if kind not in MODELS:
        raise ValueError(f"unknown baseline model {kind!r}; valid choices: {sorted(MODELS)}")
    cls, config = MODELS[kind]
    return cls(config(**settings))


def save_baseline(path: str | Path, model: nn.Module, metadata: dict[str, Any]) -> Path:
    """Write ``model`` (an LTNRelations or PrediNetRelations) and ``metadata`` to ``path``."""
    return write_checkpoint(path, {
        "format": FORMAT,
        "version": VERSION,
        "model": model.kind,
        "model_config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "metadata": metadata,
    })


def load_baseline(path: str | Path, expect: str | None = None) -> tuple[nn.Module, dict[str, Any]]:
    """(network in eval mode, metadata) from a :func:`save_baseline` file; ``expect``:
    the model kind the caller needs (another raises :class:`CheckpointError`)."""
    data = read_checkpoint(path, FORMAT, VERSION, _KEYS)
    kind = data["model"]
    if expect is not None and kind != expect:
        raise CheckpointError(f"{path} is a {kind!r} checkpoint, not {expect!r}")
    try:
        model = build_model(kind, **dict(data["model_config"]))
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path} has invalid settings: {e}") from None
    load_weights(model, data["state_dict"], path)
    return model.eval(), dict(data["metadata"])
