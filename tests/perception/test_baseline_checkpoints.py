"""The shipped ltn and predinet checkpoints: small, weights-only, trained on the noisy
sensor's data set, loaded by default."""

from __future__ import annotations

import pytest
import torch

from nesy_maniskill.learning.checkpoint import MAX_BYTES
from nesy_maniskill.perception import make_translator
from nesy_maniskill.perception.baselines.checkpoint import FORMAT
from nesy_maniskill.perception.baselines.translator import CHECKPOINTS


@pytest.mark.parametrize("kind", ["ltn", "predinet"])
def test_shipped_checkpoint_is_small_weights_only_and_trained(kind):
    path = CHECKPOINTS / f"{kind}.pt"
    assert path.stat().st_size <= MAX_BYTES
    data = torch.load(path, map_location="cpu", weights_only=True)
    assert data["format"] == FORMAT and data["model"] == kind
    meta = data["metadata"]
    generation = meta["dataset"]["generation"]
    assert generation["sensor"] == "noisy" and generation["domain_randomization"] and generation["object_set"] == "ycb"
    assert meta["dataset"]["scenes"]["train"] >= 900 and meta["epochs_run"] >= 5
    assert meta["test"]["macro_f1_all"] > 0.5  # far above chance on held-out scenes
    translator = make_translator(kind)  # the default checkpoint is this one
    assert translator.metadata == meta
