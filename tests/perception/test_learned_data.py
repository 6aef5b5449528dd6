"""The learned translator end to end on rendered scenes: generation (balance, shards,
resumption), training and post-hoc fitting on a tiny set, the translator itself, and
the shipped checkpoint inside the perception wrapper."""

import json

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch

import nesy_maniskill.tasks  # noqa: F401
from nesy_maniskill.errors import UserError
from nesy_maniskill.jobs.generate_data import main as generate_main
from nesy_maniskill.jobs.train import main as train_main
from nesy_maniskill.perception import SymbolicPerceptionWrapper, make_translator
from nesy_maniskill.perception.learned.checkpoint import (
    Checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from nesy_maniskill.perception.learned.config import ModelConfig
from nesy_maniskill.perception.learned.dataset import (
    GenerationConfig,
    generate,
    plan_scene,
    shard_name,
)
from nesy_maniskill.perception.learned.model import RelationNet
from nesy_maniskill.perception.learned.reading import SceneDataset, training_indices
from nesy_maniskill.perception.learned.translator import (
    DEFAULT_CHECKPOINT,
    LearnedConfig,
    LearnedTranslator,
)
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, Relation
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.thresholds import precision_recall_f1

SCENES, SHARD, SEED = 6, 3, 5
# Primitive objects: shards, labels, resumption and training work the same on either set,
# and these tests then run without the optional YCB models too.
TINY = GenerationConfig(scenes=SCENES, shard_size=SHARD, seed=SEED, val_fraction=0.2,
                        test_fraction=0.2, object_set="primitive")


def test_scene_plans_follow_the_balance_and_the_seed():
    config = GenerationConfig(seed=1)
    plans = [plan_scene(config, i) for i in range(4000)]
    n = np.array([p.num_objects for p in plans])
    assert n.min() == 3 and n.max() == 10
    small = n <= 4
    assert abs(small.mean() - 0.5) < 0.03  # 3 and 4 drawn 3x as often as each of 5..10
    stacked = np.array([p.prestack_prob for p in plans])
    assert abs((stacked[small] == 1.0).mean() - 0.4) < 0.04
    assert set(stacked[small]) == {0.0, 1.0} and set(stacked[~small]) == {0.5}
    assert plan_scene(config, 17) == plans[17]
    assert plan_scene(GenerationConfig(seed=2), 17) != plans[17]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    generate(TINY, out, progress=False)
    return out


@pytest.mark.slow
def test_generation_writes_shards_labels_and_splits(tiny):
    manifest = json.loads((tiny / "manifest.json").read_text())
    assert manifest["complete"] and manifest["config"] == TINY.to_dict()
    splits = manifest["splits"]
    assert sorted(splits["train"] + splits["val"] + splits["test"]) == list(range(SCENES))
    assert len(splits["val"]) == len(splits["test"]) == 1
    with h5py.File(tiny / shard_name(0), "r") as f:
        assert f["rgb"].shape == (SHARD, 224, 224, 3) and f["rgb"].dtype == np.uint8
        assert f["depth_mm"].shape == f["instance"].shape == (SHARD, 224, 224)
        assert f["on"].shape == (SHARD, 10, 10) and f["clear"].shape == (SHARD, 10)
        for s in range(SHARD):
            n = int(f["num_objects"][s])
            on, clear, touch = f["on"][s], f["clear"][s], f["touching"][s]
            np.testing.assert_array_equal(clear[:n], ~on[:n, :n].any(axis=0))
            np.testing.assert_array_equal(touch, touch.T)
            seen = f["pixels"][s] >= TINY.min_pixels
            assert seen[:n].any() and not seen[n:].any()
            boxes = f["boxes"][s][seen]
            assert (boxes > 0).all() and (boxes[:, :2] < 1).all()
            assert np.isfinite(f["points"][s][seen]).all()
            ids = set(np.unique(f["instance"][s]).tolist()) - {0}
            assert ids <= set(range(1, n + 1))


@pytest.mark.slow
def test_generation_resumes_only_missing_shards(tiny, capsys):
    path = tiny / shard_name(1)
    with h5py.File(path, "r") as f:
        before = {k: f[k][:] for k in ("reset_seed", "num_objects", "on", "left_of", "clear")}
    kept = (tiny / shard_name(0)).stat().st_mtime_ns
    path.unlink()
    report = generate(TINY, tiny, progress=False)
    assert report.rendered == SHARD and report.skipped_shards == 1
    assert (tiny / shard_name(0)).stat().st_mtime_ns == kept
    with h5py.File(path, "r") as f:
        for k, v in before.items():
            np.testing.assert_array_equal(f[k][:], v)
    with pytest.raises(UserError, match="different settings"):
        generate_main(["--out", str(tiny), "--scenes", str(SCENES + 1), "--object-set", "primitive",
                       "--no-progress"])


@pytest.mark.slow
def test_on_scenes_are_repeated_for_training(tiny):
    ds = SceneDataset(tiny)
    d = ds.read(range(SCENES), ["num_objects", "on"])
    rows = training_indices(ds, list(range(SCENES)))
    has_on = [i for i in range(SCENES) if d["on"][i].any()]
    small_on = [i for i in has_on if d["num_objects"][i] <= 4]
    big_on = [i for i in has_on if d["num_objects"][i] > 4]
    assert len(rows) == SCENES + len(small_on) + (len(big_on) + 1) // 2
    assert all(rows.count(i) == 2 for i in small_on)


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    torch.manual_seed(0)
    model = RelationNet(ModelConfig(attn_dim=64, output_stride=16)).eval()
    return save_checkpoint(tmp_path_factory.mktemp("untrained") / "u.pt", Checkpoint(model, 64))


@pytest.mark.slow
def test_translator_reads_a_dataset_frame(tiny, untrained):
    frame, truth = SceneDataset(tiny).scene(0)
    translator = make_translator("learned", checkpoint=str(untrained))
    assert isinstance(translator, LearnedTranslator) and not translator.reads_simulator
    belief = translator.translate(frame)
    assert belief.objects == truth.objects == frame.object_names
    for rel in (Relation.CLOSE_TO, Relation.TOUCHING):
        p = np.asarray(belief.probs[rel])
        np.testing.assert_allclose(p, p.T)
        assert np.all(np.diag(p) == 0)
    assert set(belief.estimates) <= set(frame.object_names) and belief.estimates
    # an object the segmentation does not show is unseen: 0.5 everywhere, no estimate
    hidden = frame.object_names[0]
    seg = np.where(frame.segmentation == frame.seg_ids[0], 0, frame.segmentation)
    blind = type(frame)(frame.rgb, frame.depth, seg, frame.intrinsics, frame.cam2world,
                        frame.object_names, frame.seg_ids)
    b2 = translator.translate(blind)
    assert hidden not in b2.estimates
    assert b2.probs[Relation.CLEAR][0] == 0.5
    assert np.all(np.asarray(b2.probs[Relation.LEFT_OF])[0, 1:] == 0.5)


def test_translator_settings_are_checked(tmp_path):
    with pytest.raises(ValueError, match="unknown setting"):
        make_translator("learned", weights="x.pt")
    with pytest.raises(ValueError, match="min_pixels"):
        LearnedConfig(min_pixels=0)
    with pytest.raises(FileNotFoundError, match="nesy-maniskill train"):
        make_translator("learned", checkpoint=str(tmp_path / "none.pt"))


@pytest.mark.slow
def test_train_cli_fits_and_scores_on_a_tiny_set(tiny, tmp_path, capsys):
    out = tmp_path / "tiny.pt"
    assert train_main(["--data", str(tiny), "--out", str(out), "--epochs", "1",
                       "--image-size", "64", "--no-progress"]) == 0
    ckpt = load_checkpoint(out)
    meta = ckpt.metadata
    assert meta["epochs_run"] == 1 and meta["dataset"]["train_scenes"] == SCENES - 2
    assert ckpt.thresholds is not None and ckpt.calibrator.method == "temperature"
    assert set(meta["test"]["relations"]) == {r.value for r in Relation}
    assert "test" in capsys.readouterr().out
    with pytest.raises(UserError, match="no manifest.json"):
        train_main(["--data", str(tmp_path), "--out", str(out)])


@pytest.mark.slow
def test_shipped_checkpoint_inside_the_wrapper():
    assert DEFAULT_CHECKPOINT.stat().st_size <= 25_000_000
    env = gym.make("NeSySimpleStack-v1", obs_mode="none", num_objects=4)
    try:
        wrapped = SymbolicPerceptionWrapper(env, translator="learned", seed=0)
        obs, info = wrapped.reset(seed=11)
        belief = obs["symbolic"]
        assert isinstance(belief, ProbabilisticSymbolicState)
        assert belief.objects == env.unwrapped.object_names
        assert info["perception"]["translator"] == "learned"
        evidence = info["perception"]["evidence"]
        assert evidence.estimates and set(evidence.estimates) <= set(belief.objects)
        thresholds = wrapped.translator.thresholds
        assert wrapped.translator.checkpoint.thresholds == thresholds
        # the shipped network reads this (unseen) scene: most atoms right
        data = paired_arrays([evidence], [env.unwrapped.symbolic_state()])
        pred = np.concatenate([p > thresholds[rel] for rel, (p, _) in data.items()])
        true = np.concatenate([y for _, y in data.values()])
        assert precision_recall_f1(pred, true)[2] > 0.8
    finally:
        env.close()
