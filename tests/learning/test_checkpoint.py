"""Checkpoint files of every kind: atomic, size-limited, weights-only, checked on reading."""

import pytest
import torch
from torch import nn

from nesy_maniskill.errors import UserError
from nesy_maniskill.learning.checkpoint import (
    CheckpointError,
    half_weights,
    load_weights,
    read_checkpoint,
    write_checkpoint,
)

FMT, KEYS = "test-kind", ("format", "version", "state_dict", "metadata")


def _net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(4, 3), nn.BatchNorm1d(3))


def _write(path, **extra):
    data = {"format": FMT, "version": 1, "state_dict": half_weights(_net()), "metadata": {"epochs": 2}}
    return write_checkpoint(path, {**data, **extra})


def test_round_trip_in_fp16_plain_data(tmp_path):
    path = _write(tmp_path / "deep" / "model.pt", metadata={"shape": (1, 2)})
    assert not path.with_suffix(".pt.partial").exists()
    data = read_checkpoint(path, FMT, 1, KEYS)
    assert data["metadata"] == {"shape": [1, 2]}  # through JSON: plain types only
    floats = [v for v in data["state_dict"].values() if v.is_floating_point()]
    assert floats and all(v.dtype == torch.float16 for v in floats)
    assert data["state_dict"]["1.num_batches_tracked"].dtype == torch.int64
    model = _net()
    load_weights(model, data["state_dict"], path)
    assert model[0].weight.dtype == torch.float32
    torch.testing.assert_close(model[0].weight, _net()[0].weight.half().float())


def test_a_file_over_the_limit_is_not_written(tmp_path):
    with pytest.raises(ValueError, match="over the 0 MB limit"):
        write_checkpoint(tmp_path / "big.pt", {"x": torch.zeros(1000)}, 100)
    assert list(tmp_path.iterdir()) == []


def test_text_file_gives_a_checkpoint_error_naming_it(tmp_path):
    """torch's unpickler fails on text with a bare KeyError (e.g. ``KeyError: 101``)."""
    bad = tmp_path / "notes.txt"
    bad.write_text("hello world, not a checkpoint\n")
    with pytest.raises(CheckpointError, match=f"{bad} is not a readable torch checkpoint"):
        read_checkpoint(bad, FMT, 1, KEYS)
    assert issubclass(CheckpointError, UserError)


def test_truncated_file_gives_a_clear_error(tmp_path):
    good = _write(tmp_path / "good.pt")
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(good.read_bytes()[:500])
    with pytest.raises(CheckpointError, match="corrupted or truncated"):
        read_checkpoint(bad, FMT, 1, KEYS)


def test_other_formats_versions_and_missing_keys_are_refused(tmp_path):
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match=f"is not a {FMT} checkpoint"):
        read_checkpoint(other, FMT, 1, KEYS)
    torch.save({"format": FMT, "version": 99}, other)
    with pytest.raises(CheckpointError, match="version 99; this code reads 1"):
        read_checkpoint(other, FMT, 1, KEYS)
    torch.save({"format": FMT, "version": 1}, other)
    with pytest.raises(CheckpointError, match="lacks"):
        read_checkpoint(other, FMT, 1, KEYS)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        read_checkpoint(tmp_path / "missing.pt", FMT, 1, KEYS)


def test_pickled_objects_are_refused(tmp_path):
    """Weights-only loading: a file holding a class instance is not read (no code runs)."""
    path = tmp_path / "pickled.pt"
    torch.save({"format": FMT, "version": 1, "obj": _net()}, path)
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        read_checkpoint(path, FMT, 1, ("format", "version"))


def test_weights_that_do_not_fit_name_what_is_wrong(tmp_path):
    state = half_weights(_net())
    state["0.weight"] = torch.zeros(5, 4)
    del state["1.bias"]
    state["2.extra"] = torch.zeros(1)
    with pytest.raises(CheckpointError, match=r"missing \['1.bias'\].*unexpected \['2.extra'\].*0.weight: \(5, 4\)"):
        load_weights(_net(), state, "x.pt")
    with pytest.raises(CheckpointError, match="not a mapping of names to tensors"):
        load_weights(_net(), {"0.weight": [1.0]}, "x.pt")
