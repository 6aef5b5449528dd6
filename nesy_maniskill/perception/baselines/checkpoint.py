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

import json
from pathlib import Path
from typing import Any

import torch
from torch import nn

from nesy_maniskill.perception.baselines.ltn_model import LTNConfig, LTNRelations
from nesy_maniskill.perception.baselines.predinet import PrediNetConfig, PrediNetRelations
from nesy_maniskill.perception.learned.checkpoint import CheckpointError, _load_weights
from nesy_maniskill.perception.learned.sensor_checkpoint import MAX_BYTES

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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {
        "format": FORMAT,
        "version": VERSION,
        "model": model.kind,
        "model_config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        # through JSON, so only plain types reach the file (weights_only loading needs that)
        "metadata": json.loads(json.dumps(metadata)),
    }
    tmp = path.with_suffix(path.suffix + ".partial")
    torch.save(data, tmp)
    size = tmp.stat().st_size
    if size > MAX_BYTES:
        tmp.unlink()
        raise ValueError(f"checkpoint would be {size / 1e6:.1f} MB, over the {MAX_BYTES / 1e6:.0f} MB limit")
    tmp.replace(path)
    return path


def load_baseline(path: str | Path, expect: str | None = None) -> tuple[nn.Module, dict[str, Any]]:
    """(network in eval mode, metadata) from a :func:`save_baseline` file; ``expect``:
    the model kind the caller needs (another raises :class:`CheckpointError`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001  (the unpickler fails on garbage in many ways)
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint (corrupted or truncated? another kind "
            f"of file?): {type(e).__name__}: {e}"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"{path} is not a {FORMAT} checkpoint (format: {got!r})")
    if data.get("version") != VERSION:
        raise CheckpointError(f"{path} has checkpoint version {data.get('version')!r}; this code reads {VERSION}")
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise CheckpointError(f"{path} lacks {missing}")
    kind = data["model"]
    if expect is not None and kind != expect:
        raise CheckpointError(f"{path} is a {kind!r} checkpoint, not {expect!r}")
    try:
        model = build_model(kind, **dict(data["model_config"]))
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path} has invalid settings: {e}") from None
    _load_weights(model, data["state_dict"], path)
    return model.eval(), dict(data["metadata"])
