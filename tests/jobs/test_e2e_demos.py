"""The oracle's demonstrations: rendered, stored, resumable, and replayable to task success."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from nesy_maniskill.jobs.cli import main as cli_main
from nesy_maniskill.jobs.demos import generate_demos, make_env
from nesy_maniskill.policies.end_to_end.demos import (
    KINDS,
    MODEL_IDS,
    DemoConfig,
    action_of,
    shard_name,
)
from nesy_maniskill.policies.end_to_end.training import (
    E2ETrainConfig,
    load_e2e_checkpoint,
    read_demos,
    train_e2e,
)
from nesy_maniskill.skills.oracle import true_estimates
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

CONFIG = DemoConfig(episodes=2, shard_size=1, image_size=64, tasks=("simple_stack",), val_every=2)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    stats = generate_demos(CONFIG, out, progress=False)
    return out, stats


@pytest.mark.slow
@pytest.mark.ycb
def test_every_decision_is_stored_with_its_identities(demos):
    out, stats = demos
    assert stats["episodes"] == 2 and stats["decisions"] >= 6
    with h5py.File(out / shard_name(0), "r") as f:
        n = int(f["ep_length"][0])
        assert f["rgb"].shape == (n, 64, 64, 3) and f["rgb"].dtype == np.uint8
        assert f["rgb"][()].std() > 5  # a rendered scene, not a blank
        models = f["ep_models"][0]
        k = int((models >= 0).sum())
        assert 3 <= k <= MAX_OBJECTS and len(set(models[:k].tolist())) == k
        assert all(0 <= m < len(MODEL_IDS) for m in models[:k])
        goal = f["ep_goal"][0]
        assert set(goal[goal[:, 0] >= 0][:, 1:].flatten().tolist()) - {-1} <= set(models[:k].tolist())
        actions, previous = f["action"][()], f["previous"][()]
        assert KINDS[actions[-1, 0]] == "stop" and KINDS[actions[0, 0]] == "pick"
        assert (previous[0] == -1).all()  # nothing happened before the first decision
        np.testing.assert_array_equal(previous[1:, :3], actions[:-1])  # each step sees the call before


@pytest.mark.slow
@pytest.mark.ycb
def test_stored_actions_replay_to_task_success(demos):
    """Replay episode 0's stored actions through the skills on the true estimates: the
    env's own evaluate calls it a success (the demonstration is a real solution)."""
    from nesy_maniskill.skills import SkillLibrary

    out, _ = demos
    with h5py.File(out / shard_name(0), "r") as f:
        seed, success = int(f["ep_reset_seed"][0]), bool(f["ep_success"][0])
        models = f["ep_models"][0]
        actions = f["action"][()]
    assert success
    env = make_env(CONFIG, "simple_stack")
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        names = u.object_names
        assert [MODEL_IDS.index(s.model_id) for s in u.catalogue()] == models[: len(names)].tolist()
        lib = SkillLibrary(env, robot=CONFIG.robot, seed=seed)  # as the recorder plans
        assert not bool(u.evaluate()["success"][0])
        for codes in actions:
            action = action_of(codes, names, models[: len(names)])
            if action is None:
                break
            assert lib.execute(action, true_estimates(env)).outcome.success, action
        assert bool(lib.settle_and_evaluate()["success"][0])
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.ycb
def test_rerunning_resumes_and_keeps_finished_shards(demos):
    out, _ = demos
    before = (out / shard_name(1)).stat().st_mtime_ns
    stats = generate_demos(CONFIG, out, progress=False)
    assert (out / shard_name(1)).stat().st_mtime_ns == before and stats["episodes"] == 2
    with pytest.raises(ValueError, match="other settings"):
        generate_demos(DemoConfig(episodes=2, shard_size=1, image_size=96, tasks=("simple_stack",)), out)
    cut = generate_demos(DemoConfig(episodes=1, shard_size=1, image_size=64, tasks=("simple_stack",),
                                    val_every=2), out, progress=False)
    assert cut["episodes"] == 1 and (out / shard_name(1)).stat().st_mtime_ns == before  # the set is cut, not redone
    generate_demos(CONFIG, out, progress=False)  # and grows back from the shards it kept
    assert (out / shard_name(1)).stat().st_mtime_ns == before


@pytest.mark.slow
@pytest.mark.ycb
def test_training_on_the_demos_writes_a_checkpoint(demos, tmp_path):
    out, _ = demos
    data = read_demos(out)
    assert data.val.tolist() == [False, True] and data.rgb.shape[1:] == (64, 64, 3)
    meta = train_e2e(E2ETrainConfig(epochs=2, train_layer4=False), out, tmp_path / "e2e.pt", progress=False)
    assert meta["train_episodes"] == meta["val_episodes"] == 1 and meta["epochs_run"] == 2
    assert len(meta["history"]) == 2 and set(meta["val"]) >= {"kind", "object", "target", "decision"}
    _, loaded = load_e2e_checkpoint(tmp_path / "e2e.pt")
    assert loaded["best_epoch"] == meta["best_epoch"]


def test_the_cli_refuses_bad_settings_in_one_line(tmp_path, capsys):
    assert cli_main(["generate-data", "--demos", "--out", str(tmp_path), "--episodes", "0"]) != 0
    assert "episodes must be an integer >= 1" in capsys.readouterr().err
    assert cli_main(["generate-data", "--demos", "--out", str(tmp_path), "--tasks", "tower"]) != 0
    assert "unknown task(s) ['tower']" in capsys.readouterr().err
