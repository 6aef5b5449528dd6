"""The ``ltn`` baseline: LTN predicates over the rgbd detector's objects, its knowledge
base, training, checkpoints and the translator, on a tiny generated set."""

from __future__ import annotations

import ast
import inspect

import numpy as np
import pytest
import torch

from nesy_maniskill.learning.checkpoint import CheckpointError
from nesy_maniskill.perception import make_translator
from nesy_maniskill.perception.baselines import features, translator
from nesy_maniskill.perception.baselines.checkpoint import load_baseline, save_baseline
from nesy_maniskill.perception.baselines.data import Batch
from nesy_maniskill.perception.baselines.features import N_OBJECT
from nesy_maniskill.perception.baselines.training import train_step
from nesy_maniskill.perception.learned.reading import SceneDataset
from nesy_maniskill.perception.learned.sensor_reading import sensor_scene
from nesy_maniskill.perception.learned.sensor_translator import DEFAULT_CHECKPOINT as LEARNED_RGBD
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import RELATIONS
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

pytestmark = [pytest.mark.slow, pytest.mark.ycb]


def test_detector_features_cover_the_scene(baseline_data):
    _, arrays = baseline_data
    assert arrays.features.shape == (8, MAX_OBJECTS, N_OBJECT) and arrays.features.dtype == np.float32
    n = arrays.num_objects
    present = np.arange(MAX_OBJECTS)[None] < n[:, None]
    assert not (arrays.seen & ~present).any()  # padding is never seen
    assert arrays.seen.sum() >= 0.5 * present.sum()  # rgbd finds most objects
    assert np.isfinite(arrays.features).all() and not arrays.features[~arrays.seen].any()
    assert arrays.pairs.any() and arrays.clear.any()


def test_forward_shapes_and_truth_range(baseline_data, baseline_model):
    _, arrays = baseline_data
    batch = Batch.of(arrays)
    pair, clear = baseline_model("ltn", arrays).truths(batch.features, batch.seen)
    assert pair.shape == (8, MAX_OBJECTS, MAX_OBJECTS, 4) and clear.shape == (8, MAX_OBJECTS)
    assert ((pair >= 0) & (pair <= 1)).all() and ((clear >= 0) & (clear <= 1)).all()


def test_one_training_step_lowers_the_loss(baseline_data, baseline_model):
    _, arrays = baseline_data
    model = baseline_model("ltn", arrays)
    batch = Batch.of(arrays)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    before = train_step(model, batch, opt)
    assert 0 < before < 1
    with torch.no_grad():
        assert float(model.loss(batch)) < before


def test_axiom_satisfaction_rises_with_training(baseline_data, baseline_model):
    _, arrays = baseline_data
    model = baseline_model("ltn", arrays)
    batch = Batch.of(arrays)
    labels, axioms = model.formulas(batch)
    assert len(labels) == 10 and len(axioms) == 12
    before = model.axiom_satisfaction(batch)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(25):
        train_step(model, batch, opt)
    after = model.axiom_satisfaction(batch)
    assert after > before + 0.02, (before, after)


def test_checkpoint_round_trip_and_clear_errors(baseline_data, tmp_path, baseline_model):
    _, arrays = baseline_data
    model = baseline_model("ltn", arrays).eval()
    path = save_baseline(tmp_path / "ltn.pt", model, {"note": "test"})
    assert path.stat().st_size < 25_000_000
    data = torch.load(path, weights_only=True)
    assert data["format"] == "nesy-maniskill-baseline" and data["model"] == "ltn"
    loaded, meta = load_baseline(path, expect="ltn")
    batch = Batch.of(arrays)
    with torch.no_grad():
        for a, b in zip(model.truths(batch.features, batch.seen), loaded.truths(batch.features, batch.seen),
                        strict=True):
            assert torch.allclose(a, b)
    assert meta == {"note": "test"}
    with pytest.raises(CheckpointError, match="is a 'ltn' checkpoint, not 'predinet'"):
        load_baseline(path, expect="predinet")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        load_baseline(bad)
    with pytest.raises(CheckpointError, match="is not a nesy-maniskill-baseline checkpoint"):
        load_baseline(LEARNED_RGBD)
    with pytest.raises(FileNotFoundError, match="train --model ltn"):
        make_translator("ltn", checkpoint=str(tmp_path / "missing.pt"))


def test_translator_gives_a_thresholded_belief_from_the_sensors(baseline_data, tmp_path, baseline_model):
    root, arrays = baseline_data
    path = save_baseline(tmp_path / "ltn.pt", baseline_model("ltn", arrays).eval(), {})
    frame, _ = sensor_scene(SceneDataset(root), 0)
    assert isinstance(frame, SensorFrame)
    tr = make_translator("ltn", checkpoint=str(path))
    assert tr.privileged is False
    belief = tr.translate(frame)
    assert belief.objects == frame.object_names
    seen = np.array([name in belief.estimates for name in frame.object_names])
    assert seen.any()
    for rel in RELATIONS:
        p = np.asarray(belief.probs[rel])
        mask = seen if rel.arity == 1 else seen[:, None] & seen[None] & ~np.eye(len(seen), dtype=bool)
        assert set(np.unique(p[mask])) <= {0.0, 1.0}  # deterministic: a symbolic state
        rest = ~mask if rel.arity == 1 else ~mask & ~np.eye(len(seen), dtype=bool)
        assert np.all(p[rest] == 0.5)  # atoms about unseen objects
    fuzzy = make_translator("ltn", checkpoint=str(path), deterministic=False).translate(frame)
    on = np.asarray(fuzzy.probs[RELATIONS[0]])
    assert ((on > 0) & (on < 1)).any()


def test_nothing_of_the_simulator_is_read():
    for module in (features, translator):
        names = {n.attr if isinstance(n, ast.Attribute) else getattr(n, "id", "")
                 for n in ast.walk(ast.parse(inspect.getsource(module)))}
        assert not names & {"segmentation", "instance", "symbolic_state", "env", "aabb_lo", "poses"}


def test_the_train_command_trains_a_baseline(baseline_data, tmp_path):
    from nesy_maniskill.errors import UserError
    from nesy_maniskill.jobs.train import main

    root, _ = baseline_data
    out, cache = tmp_path / "cli.pt", tmp_path / "features.npz"
    args = ["--data", str(root), "--epochs", "1", "--batch-size", "4", "--no-progress",
            "--features-cache", str(cache)]
    assert main(["--model", "ltn", "--out", str(out), *args]) == 0
    model, meta = load_baseline(out, expect="ltn")
    assert meta["epochs_run"] == 1 and meta["dataset"]["scenes"] == {"train": 4, "val": 2, "test": 2}
    assert 0 <= meta["test"]["macro_f1_all"] <= 1 and 0 < meta["test"]["axiom_satisfaction"] <= 1
    assert cache.is_file()
    assert main(["--model", "predinet", "--out", str(tmp_path / "p.pt"), *args]) == 0  # reads the cache
    _, meta2 = load_baseline(tmp_path / "p.pt", expect="predinet")
    assert meta2["features_seconds"] < meta["features_seconds"]
    assert meta2["test"]["relations"]["On"]["all"]["atoms"] == meta["test"]["relations"]["On"]["all"]["atoms"]
    with pytest.raises(UserError, match=r"\['--image-size'\] apply to the learned translator only"):
        main(["--model", "predinet", "--data", str(root), "--out", str(out), "--image-size", "64"])


def test_the_features_cache_is_refused_for_another_data_set(baseline_data, tmp_path):
    from nesy_maniskill.perception.baselines.data import split_arrays
    from nesy_maniskill.perception.rgbd.translator import RGBDTranslator

    root, arrays = baseline_data
    dataset, detector = SceneDataset(root), RGBDTranslator()
    cache = tmp_path / "f.npz"
    first = split_arrays(dataset, {"train": [0, 1], "val": []}, detector, cache)
    assert first["val"] is None and np.array_equal(first["train"].features, arrays.features[:2])
    again = split_arrays(dataset, {"train": [0, 1], "val": []}, detector, cache)
    assert np.array_equal(again["train"].pairs, first["train"].pairs)
    other = split_arrays(dataset, {"train": [2, 3], "val": []}, detector, cache)  # other scenes: recomputed
    assert np.array_equal(other["train"].features, arrays.features[2:4])
