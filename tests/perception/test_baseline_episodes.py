"""One closed-loop episode per baseline policy on sensor-only perception (noisy sensor,
domain randomization, real skills). The ltn and predinet networks are trained here for a
few epochs on the tiny set (predinet has no shipped checkpoint yet, and the test is about
the loop, not the figures); ns-vqa runs on the shipped learned-rgbd checkpoint."""

from __future__ import annotations

import pytest

from nesy_maniskill.eval.episode import EpisodeRequest, EpisodeSpec
from nesy_maniskill.eval.records import load_frame
from nesy_maniskill.eval.runner import run_episode
from nesy_maniskill.perception.baselines.training import BaselineTrainConfig, train_baseline
from nesy_maniskill.tasks.config import EnvConfig

pytestmark = [pytest.mark.slow, pytest.mark.ycb]


@pytest.fixture(scope="module")
def cache():
    cache: dict = {}
    yield cache
    if "env" in cache:
        cache["env"].close()


@pytest.mark.parametrize("policy", ["ltn", "predinet", "ns-vqa"])
def test_an_episode_runs_on_each_baseline(policy, baseline_data, tmp_path, cache):
    settings: tuple = ()
    if policy != "ns-vqa":
        root, _ = baseline_data
        path = tmp_path / f"{policy}.pt"
        train_baseline(BaselineTrainConfig(model=policy, epochs=3, batch_size=4), root, path, progress=False)
        settings = (("checkpoint", str(path)),)
    spec = EpisodeSpec(
        task="simple_stack", policy=policy, seed=11,
        translator=policy if settings else "rgbd", translator_config=settings, max_actions=4,
        env=EnvConfig("simple_stack", object_set="ycb", num_objects=3, sensor="noisy", domain_randomization=True),
    )
    result = run_episode(EpisodeRequest(spec, frame_path=tmp_path / "first.npz"), cache)
    assert result.failure is None or not result.failure.startswith("error"), result.failure
    assert len(result.decisions) >= 1 and len(result.perception_ms) >= 1 and result.info_actions == 0
    assert result.verdict is not None and result.verdict.goal_total >= 1
    perceivers = [p for key, p in cache["perceivers"].items() if key[0] == policy]
    assert len(perceivers) == 1
    (perceiver,) = perceivers
    assert perceiver.translator.name == policy and not perceiver.translator.privileged
    assert perceiver.refine_with_mrf is False
    first = load_frame(tmp_path / "first.npz")  # what the translator saw: no segmentation
    assert first["rgb"].ndim == 3 and not first["instance"].any()
