"""The end-to-end network, its training step and its checkpoints, on tiny in-memory data (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nesy_maniskill.learning.checkpoint import CheckpointError
from nesy_maniskill.policies.end_to_end.demos import KINDS, TABLE_ID, DemoConfig
from nesy_maniskill.policies.end_to_end.model import NUM_IDS, NUM_TARGETS, E2EConfig, E2ENet, Steps
from nesy_maniskill.policies.end_to_end.training import (
    DemoSet,
    batch_of,
    load_e2e_checkpoint,
    losses,
    pixels,
    read_demos,
    save_e2e_checkpoint,
    score,
)

SIZE = 64


def tiny_set(episodes: int = 4, steps: int = 3, seed: int = 0) -> DemoSet:
    """Random images; every episode picks identity 1, places it on 2, then stops."""
    rng = np.random.default_rng(seed)
    n = episodes * steps
    action = np.tile(np.array([[0, 1, -1], [1, 1, 2], [2, -1, -1]], dtype=np.int16), (episodes, 1))
    previous = np.tile(np.array([[-1, -1, -1, -1], [0, 1, -1, 1], [1, 1, 2, 1]], dtype=np.int16), (episodes, 1))
    models = np.full((episodes, 10), -1, dtype=np.int16)
    models[:, :3] = [1, 2, 5]
    goal = np.full((episodes, 4, 3), -1, dtype=np.int16)
    goal[:, 0] = (0, 1, 2)
    return DemoSet(rng.integers(0, 255, (n, SIZE, SIZE, 3), dtype=np.uint8), action, previous,
                   np.arange(episodes) * steps, np.full(episodes, steps), models, goal,
                   np.arange(episodes) % 2 == 1, np.ones(episodes, bool), DemoConfig(image_size=SIZE))


@pytest.fixture(scope="module")
def model() -> E2ENet:
    torch.manual_seed(0)
    return E2ENet(E2EConfig(image_size=SIZE, embed=32, hidden=32, id_dim=8))


def test_forward_shapes_and_masks(model):
    data = tiny_set()
    steps, target = batch_of(data, np.array([0, 1]), pixels(data))
    assert steps.images.shape == (2, 3, 3, SIZE, SIZE) and target.shape == (2, 3, 3)
    out, (h, c) = model.eval()(steps)
    assert out["kind"].shape == (2, 3, len(KINDS))
    assert out["object"].shape == (2, 3, NUM_IDS) and out["h"].shape == (2, 3, 32)
    assert h.shape == c.shape == (1, 2, 32)
    allowed = {1, 2, 5}
    best = out["object"].argmax(-1)
    assert set(best.flatten().tolist()) <= allowed  # only this episode's identities can be named
    tgt = model.target_logits(out["h"], torch.full((2, 3), 2), out["mask"])
    assert tgt.shape == (2, 3, NUM_TARGETS)
    finite = (tgt[0, 0] > torch.finfo(tgt.dtype).min).nonzero().flatten().tolist()
    assert finite == [1, 5, TABLE_ID]  # the episode's others and the table, never the object itself


def test_cached_features_give_the_pixels_result(model):
    data = tiny_set()
    steps, _ = batch_of(data, np.array([0]), pixels(data))
    with torch.no_grad():
        direct, _ = model.eval()(steps)
        feats = model.trunk(pixels(data))
        cached, _ = model(Steps(feats[torch.arange(3)][None], steps.previous, steps.goal, steps.models, steps.valid))
    torch.testing.assert_close(direct["kind"], cached["kind"])


def test_one_training_step_lowers_the_loss(model):
    data = tiny_set()
    images = pixels(data)
    steps, target = batch_of(data, np.arange(4), images)
    model.train()
    opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=0.05)
    before, _ = losses(model, steps, target)
    opt.zero_grad()
    before.backward()
    opt.step()
    after, _ = losses(model, steps, target)
    assert float(after) < float(before)


def test_score_counts_each_head():
    torch.manual_seed(1)
    net = E2ENet(E2EConfig(image_size=SIZE, embed=16, hidden=16, id_dim=4))
    data = tiny_set()
    s = score(net, data, np.array([1, 3]), pixels(data))
    assert set(s) == {"kind", "object", "target", "decision", "loss"}
    assert all(0.0 <= s[k] <= 1.0 for k in ("kind", "object", "target", "decision"))
    assert s["decision"] <= s["kind"]


def test_checkpoint_round_trip(model, tmp_path):
    path = save_e2e_checkpoint(tmp_path / "e2e.pt", model, {"episodes": 4})
    raw = torch.load(path, weights_only=True)  # plain tensors and dicts only
    assert raw["format"] == "nesy-maniskill-end-to-end"
    loaded, meta = load_e2e_checkpoint(path)
    assert meta == {"episodes": 4} and loaded.config == model.config and not loaded.training
    data = tiny_set()
    steps, _ = batch_of(data, np.array([0]), pixels(data))
    with torch.no_grad():
        a, _ = model.eval()(steps)
        b, _ = loaded(steps)
    torch.testing.assert_close(a["kind"], b["kind"], atol=2e-2, rtol=2e-2)  # fp16 weights


def test_corrupted_or_foreign_files_raise_one_clear_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        load_e2e_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "nesy-maniskill-learned-rgbd", "version": 1}, other)
    with pytest.raises(CheckpointError, match="is not a nesy-maniskill-end-to-end checkpoint"):
        load_e2e_checkpoint(other)
    with pytest.raises(FileNotFoundError):
        load_e2e_checkpoint(tmp_path / "missing.pt")


def test_reading_a_folder_without_demos_says_so(tmp_path):
    with pytest.raises(ValueError, match="holds no demo set"):
        read_demos(tmp_path)


def test_the_train_command_checks_its_options_and_data(tmp_path, capsys):
    from nesy_maniskill.jobs.cli import main as cli_main

    base = ["train", "--model", "end-to-end", "--data", str(tmp_path), "--out", str(tmp_path / "e2e.pt")]
    assert cli_main([*base, "--config", "cpu"]) != 0
    assert "['--config'] do not apply to --model end-to-end" in capsys.readouterr().err
    assert cli_main(base) != 0
    assert "holds no demo set" in capsys.readouterr().err
    assert cli_main(["train", "--data", str(tmp_path), "--out", "x.pt", "--freeze-encoder"]) != 0
    assert "--freeze-encoder to --model end-to-end only" in capsys.readouterr().err
