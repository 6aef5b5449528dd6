"""Checkpoint files every learned part of the project writes: plain dicts of tensors and JSON.

A checkpoint is a plain dict that ``torch.load(weights_only=True)`` can read (no pickled
classes), so loading one never runs code: a format tag and version, naming its kind, and
whatever that kind keeps (typically an architecture, weights in fp16 and JSON-like
metadata). Here is what every kind shares: writing a dict atomically within the shipping
limit (:func:`write_checkpoint`), reading one back with its format, version and keys
checked (:func:`read_checkpoint`), fp16 weights (:func:`half_weights`) and loading weights
with a message that names what does not fit (:func:`load_weights`). Anything unusable (a
truncated file, another kind of checkpoint, a state dict that does not fit the
architecture) raises :class:`CheckpointError` saying what is wrong. The learned
translators, the perception baselines, ``sac`` and ``end-to-end`` use them with their own
tags.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from nesy_maniskill.errors import UserError

MAX_BYTES = 25_000_000
"""The shipping limit of a checkpoint (issues 15, 17, 18)."""


class CheckpointError(UserError, ValueError):
    """A checkpoint that cannot be used: unreadable, of another format, or mismatched."""


def half_weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """``model``'s state dict on the CPU, floating-point tensors in fp16 (half the file)."""
    return {k: v.detach().to("cpu", torch.float16) if v.is_floating_point() else v.detach().cpu()
            for k, v in model.state_dict().items()}


def write_checkpoint(path: str | Path, data: dict[str, Any], max_bytes: int = MAX_BYTES) -> Path:
    """Write the checkpoint dict ``data`` to ``path`` (parents created) through a
    ``.partial`` file renamed into place, so a crash never leaves half a checkpoint; its
    ``metadata`` goes through JSON first, so only plain types reach the file (weights-only
    loading refuses anything else, e.g. torch's own version string class). A file over
    ``max_bytes`` is not written: a ``ValueError`` says by how much."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if "metadata" in data:
        data = {**data, "metadata": json.loads(json.dumps(data["metadata"]))}
    tmp = path.with_suffix(path.suffix + ".partial")
    torch.save(data, tmp)
    size = tmp.stat().st_size
    if size > max_bytes:
        tmp.unlink()
        raise ValueError(f"checkpoint would be {size / 1e6:.1f} MB, over the {max_bytes / 1e6:.0f} MB limit")
    tmp.replace(path)
    return path


def read_checkpoint(path: str | Path, fmt: str, version: int, keys: tuple[str, ...]) -> dict[str, Any]:
    """The dict a :func:`write_checkpoint` file holds, read weights-only; a missing file
    raises ``FileNotFoundError``, anything unreadable, of another format or version, or
    lacking one of ``keys`` raises :class:`CheckpointError` saying which."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001  (the unpickler fails on garbage in many ways, e.g. KeyError)
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint (corrupted or truncated? another kind "
            f"of file?): {type(e).__name__}: {e}"
        ) from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"{path} is not a {fmt} checkpoint (format: {got!r})")
    if data.get("version") != version:
        raise CheckpointError(f"{path} has checkpoint version {data.get('version')!r}; this code reads {version}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise CheckpointError(f"{path} lacks {missing}")
    return data


def load_weights(model: torch.nn.Module, state: Any, path: str | Path) -> None:
    """Load ``state`` into ``model``, cast to its dtypes; weights that do not fit its
    architecture raise :class:`CheckpointError` naming the missing, unexpected and
    misshapen tensors."""
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{path}: state_dict is not a mapping of names to tensors")
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: {tuple(state[k].shape)} vs {tuple(v.shape)}"
              for k, v in own.items() if k in state and state[k].shape != v.shape]
    if missing or unexpected or shapes:
        raise CheckpointError(
            f"{path}: weights do not fit the architecture {_architecture(model)}: "
            f"missing {missing[:5]}{'...' if len(missing) > 5 else ''}, "
            f"unexpected {unexpected[:5]}{'...' if len(unexpected) > 5 else ''}, "
            f"shape mismatches {shapes[:5]}{'...' if len(shapes) > 5 else ''}"
        )
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in state.items()})


def _architecture(model: torch.nn.Module) -> Any:
    config = getattr(model, "config", None)
    return config.to_dict() if hasattr(config, "to_dict") else type(model).__name__
