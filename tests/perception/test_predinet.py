"""The ``predinet`` baseline: PrediNet's relation module over the rgbd detector's
objects, its training step, checkpoints and the translator, on a tiny generated set."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nesy_maniskill.learning.checkpoint import CheckpointError
from nesy_maniskill.perception import make_translator
from nesy_maniskill.perception.baselines.checkpoint import load_baseline, save_baseline
from nesy_maniskill.perception.baselines.data import Batch
from nesy_maniskill.perception.baselines.training import train_step
from nesy_maniskill.perception.learned.reading import SceneDataset
from nesy_maniskill.perception.learned.sensor_reading import sensor_scene
from nesy_maniskill.symbolic.atoms import RELATIONS
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

pytestmark = [pytest.mark.slow, pytest.mark.ycb]


def test_forward_shapes_and_attention_ignores_unseen_objects(baseline_data, baseline_model):
    _, arrays = baseline_data
    model = baseline_model("predinet", arrays).eval()
    batch = Batch.of(arrays)
    pair, clear = model.truths(batch.features, batch.seen)
    assert pair.shape == (8, MAX_OBJECTS, MAX_OBJECTS, 4) and clear.shape == (8, MAX_OBJECTS)
    assert torch.isfinite(pair).all() and torch.isfinite(clear).all()
    # what an unseen (masked) object's row holds cannot change any answer
    noisy = batch.features.clone()
    noisy[~batch.seen] = torch.randn(int((~batch.seen).sum()), noisy.shape[-1])
    pair2, clear2 = model.truths(noisy, batch.seen)
    both = batch.seen[:, :, None] & batch.seen[:, None, :]
    assert torch.allclose(pair[both], pair2[both], atol=1e-6)
    assert torch.allclose(clear[batch.seen], clear2[batch.seen], atol=1e-6)


def test_one_training_step_lowers_the_loss(baseline_data, baseline_model):
    _, arrays = baseline_data
    model = baseline_model("predinet", arrays)
    batch = Batch.of(arrays)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    before = train_step(model, batch, opt)
    with torch.no_grad():
        assert float(model.loss(batch)) < before


def test_checkpoint_round_trip_and_corrupted_file(baseline_data, tmp_path, baseline_model):
    _, arrays = baseline_data
    model = baseline_model("predinet", arrays).eval()
    path = save_baseline(tmp_path / "predinet.pt", model, {"epochs": 0})
    loaded, meta = load_baseline(path, expect="predinet")
    assert loaded.config == model.config and meta == {"epochs": 0}
    batch = Batch.of(arrays)
    with torch.no_grad():
        assert torch.allclose(model.truths(batch.features, batch.seen)[0],
                              loaded.truths(batch.features, batch.seen)[0])
    data = torch.load(path, weights_only=True)
    data["state_dict"]["w_k.weight"] = torch.zeros(3, 3)
    torch.save(data, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="do not fit the architecture"):
        load_baseline(tmp_path / "mismatch.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        make_translator("predinet", checkpoint=str(tmp_path / "garbage.pt"))
    with pytest.raises(CheckpointError, match="not 'ltn'"):
        make_translator("ltn", checkpoint=str(path))


def test_translator_reads_a_sensor_frame(baseline_data, tmp_path, baseline_model):
    root, arrays = baseline_data
    path = save_baseline(tmp_path / "predinet.pt", baseline_model("predinet", arrays).eval(), {})
    frame, _ = sensor_scene(SceneDataset(root), 1)
    belief = make_translator("predinet", checkpoint=str(path)).translate(frame)
    assert belief.objects == frame.object_names and belief.estimates
    for rel in RELATIONS:
        p = np.asarray(belief.probs[rel])
        assert set(np.unique(p)) <= {0.0, 0.5, 1.0}
        if rel.arity == 2:
            assert np.all(np.diag(p) == 0.0)


def test_slot_permutation_moves_labels_with_their_objects(baseline_data):
    _, arrays = baseline_data
    batch = Batch.of(arrays)
    p = batch.permuted(torch.Generator().manual_seed(1))
    for k in range(len(arrays)):
        order = [int(torch.nonzero((batch.features[k] == row).all(1) & (batch.seen[k] == s))[0])
                 if s else -1 for row, s in zip(p.features[k], p.seen[k], strict=True)]
        seen = [i for i, o in enumerate(order) if o >= 0]
        assert sorted(order[i] for i in seen) == sorted(torch.nonzero(batch.seen[k]).flatten().tolist())
        for i in seen:
            assert p.clear[k, i] == batch.clear[k, order[i]]
            for j in seen:
                assert torch.equal(p.pairs[k, i, j], batch.pairs[k, order[i], order[j]])
