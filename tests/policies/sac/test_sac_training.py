"""SAC training: replay shapes, one update lowers the loss, a tiny run's curve, the
checkpoint's round trip and its errors, and the ``train --model sac`` command."""

import json

import numpy as np
import pytest
import torch

from nesy_maniskill.jobs.train import main as train_main
from nesy_maniskill.learning.checkpoint import CheckpointError
from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.policies.sac.loss import sac_losses
from nesy_maniskill.policies.sac.model_env import ModelEnv
from nesy_maniskill.policies.sac.networks import NetConfig
from nesy_maniskill.policies.sac.policy import CHECKPOINT
from nesy_maniskill.policies.sac.training import (
    Learner,
    Replay,
    SACConfig,
    load_checkpoint,
    save_checkpoint,
    train,
)

TINY = SACConfig(envs=8, total_steps=1_200, random_steps=400, batch_size=32, log_every=400,
                 eval_episodes=4, time_limit_min=None, net=NetConfig((32,)))


def _filled_replay(n_steps=20, seed=0):
    env, rng = ModelEnv(8, TINY.env, seed), np.random.default_rng(seed)
    replay = Replay(500, rng)
    obs, mask, _ = env.observe()
    for _ in range(n_steps):
        a = (rng.random(mask.shape) * mask).argmax(axis=1)
        st = env.step(a)
        replay.add(obs, mask, a, st.reward * 0.1, st.obs, st.mask, st.terminated.astype(np.float32))
        env.reset_ended(st.terminated | st.truncated)
        obs, mask, _ = env.observe()
    return replay


def test_networks_and_batches_have_the_table_shapes():
    learner, batch = Learner(TINY), _filled_replay().sample(16)
    assert batch.obs.shape == (16, F.FEATURE_SIZE) and batch.mask.shape == (16, F.NUM_ACTIONS)
    logits = learner.actor(batch.obs, batch.mask)
    assert logits.shape == (16, F.NUM_ACTIONS) and torch.isinf(logits[~batch.mask]).all()
    assert learner.critic(batch.obs).shape == (2, 16, F.NUM_ACTIONS)
    a = learner.act(batch.obs.numpy(), batch.mask.numpy())
    assert batch.mask.numpy()[np.arange(16), a].all()


def test_one_update_lowers_the_critic_loss_on_a_tiny_set():
    learner, batch = Learner(TINY), _filled_replay().sample(64)

    def critic_loss():
        with torch.no_grad():
            return sac_losses(batch, learner.actor, learner.critic, learner.target, learner.log_alpha,
                              TINY.gamma, TINY.entropy_ratio).critic.item()

    before = critic_loss()
    learner.update(batch)
    assert critic_loss() < before


def test_a_tiny_run_logs_the_curve_and_the_checkpoint_round_trips(tmp_path):
    learner, meta = train(TINY, progress=False)
    assert meta["steps"] >= TINY.total_steps and len(meta["curve"]) == 3
    point = meta["curve"][-1]
    assert {"steps", "return", "success", "success_by_family", "critic", "alpha"} <= set(point)
    assert set(meta["eval"]) == set(TINY.env.families)
    path = tmp_path / "sac.pt"
    save_checkpoint(path, learner, meta)
    raw = torch.load(path, weights_only=True)  # plain tensors and dicts only
    assert raw["format"] == "nesy_maniskill.sac"
    actor, config, meta2 = load_checkpoint(path)
    assert config == TINY and meta2["steps"] == meta["steps"]
    obs = torch.rand(3, F.FEATURE_SIZE)
    mask = torch.ones(3, F.NUM_ACTIONS, dtype=torch.bool)
    assert torch.equal(actor(obs, mask), learner.actor(obs, mask))


def test_broken_and_foreign_checkpoints_are_refused_by_name(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        load_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "nesy-maniskill-baseline", "state": {}}, other)
    with pytest.raises(CheckpointError, match="is not a nesy_maniskill.sac checkpoint"):
        load_checkpoint(other)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")


def test_train_command_dispatches_sac_and_writes_the_curve(tmp_path, capsys):
    out = tmp_path / "sac.pt"
    assert train_main(["--model", "sac", "--out", str(out), "--steps", "300", "--envs", "4", "--eval-episodes", "4",
                       "--curve-dir", str(tmp_path / "curve"), "--no-progress"]) == 0
    curve = json.loads((tmp_path / "curve" / "curve.json").read_text())
    assert curve["steps"] >= 300 and (tmp_path / "curve" / "curve.png").stat().st_size > 0
    assert load_checkpoint(out)[2]["steps"] == curve["steps"]
    assert "model success" in capsys.readouterr().out


def test_the_shipped_checkpoint_is_small_and_loads():
    assert CHECKPOINT.stat().st_size <= 25 * 2**20
    _, config, meta = load_checkpoint(CHECKPOINT)
    assert meta["steps"] >= 1_000_000 and len(meta["curve"]) >= 100
