"""Checkpoints round-trip (fp16 weights, decision settings, metadata) and bad ones are refused."""

import pytest
import torch

from nesy_maniskill.learning.checkpoint import CheckpointError
from nesy_maniskill.perception.learned.checkpoint import (
    Checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from nesy_maniskill.perception.learned.config import ModelConfig
from nesy_maniskill.perception.learned.model import RelationNet
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.thresholds import OnGeometry, Thresholds

SMALL = ModelConfig(attn_dim=64, output_stride=16)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    torch.manual_seed(0)
    model = RelationNet(SMALL).eval()
    ckpt = Checkpoint(
        model,
        image_size=64,
        thresholds=Thresholds(on=0.35, touching=0.6),
        calibrator=Calibrator("temperature", scales=(0.5, 1.0, 2.0, 1.0, 0.8)),
        on_geometry=OnGeometry(min_z_gap=0.03),
        metadata={"epochs_run": 3, "test": {"macro_f1": 0.5}},
    )
    path = save_checkpoint(tmp_path_factory.mktemp("ckpt") / "model.pt", ckpt)
    return model, path


def test_round_trip_keeps_weights_settings_and_metadata(saved):
    model, path = saved
    loaded = load_checkpoint(path)
    for k, v in model.state_dict().items():
        w = loaded.model.state_dict()[k]
        assert w.dtype == v.dtype
        torch.testing.assert_close(w, v.half().to(v.dtype) if v.is_floating_point() else v)
    assert loaded.model.config == SMALL and loaded.image_size == 64
    assert loaded.thresholds[Relation.ON] == 0.35 and loaded.thresholds[Relation.TOUCHING] == 0.6
    assert loaded.calibrator.temperature(Relation.ON) == pytest.approx(2.0)
    assert loaded.on_geometry.min_z_gap == 0.03
    assert loaded.metadata["test"]["macro_f1"] == 0.5
    assert not loaded.model.training
    images = torch.randint(0, 256, (1, 3, 64, 64), dtype=torch.uint8)
    with torch.no_grad():
        a, b = model.detect(images)[1], loaded.model.detect(images)[1]
    torch.testing.assert_close(a, b, atol=2e-2, rtol=0)  # fp16 weights


def test_the_file_is_plain_data(saved):
    data = torch.load(saved[1], weights_only=True)
    assert data["format"] == "nesy-maniskill-learned-translator"
    assert all(v.dtype == torch.float16 for v in data["state_dict"].values() if v.is_floating_point())


def test_other_kinds_of_checkpoint_are_refused(tmp_path):
    """Reading itself is checked in tests/learning; here: the learned translator's own tag."""
    other = tmp_path / "other.pt"
    torch.save({"format": "nesy-maniskill-learned-rgbd", "version": 1}, other)
    with pytest.raises(CheckpointError, match="is not a nesy-maniskill-learned-translator"):
        load_checkpoint(other)


def test_weights_of_another_architecture_are_refused(saved, tmp_path):
    data = torch.load(saved[1], weights_only=True)
    data["model_config"] = {**data["model_config"], "attn_dim": 128}
    path = tmp_path / "mismatch.pt"
    torch.save(data, path)
    with pytest.raises(CheckpointError, match="do not fit the architecture.*shape mismatches"):
        load_checkpoint(path)
    data["model_config"] = {**data["model_config"], "heads": 4}
    torch.save(data, path)
    with pytest.raises(CheckpointError, match="invalid settings.*unknown model setting"):
        load_checkpoint(path)
