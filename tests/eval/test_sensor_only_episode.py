"""A closed-loop episode on sensor-only perception: the noisy sensor with domain
randomization, the `rgbd` translator, the `nesy` policy and the real skills."""

import pytest

from nesy_maniskill.eval.episode import EpisodeRequest, EpisodeSpec
from nesy_maniskill.eval.runner import run_episode
from nesy_maniskill.tasks.config import EnvConfig


@pytest.mark.slow
@pytest.mark.ycb
def test_an_episode_runs_on_sensor_only_perception():
    spec = EpisodeSpec(
        task="simple_stack", policy="nesy", seed=11, translator="rgbd", max_actions=6,
        env=EnvConfig("simple_stack", object_set="ycb", num_objects=3, sensor="noisy", domain_randomization=True),
    )
    cache: dict = {}
    result = run_episode(EpisodeRequest(spec), cache)
    assert result.failure is None or not result.failure.startswith("error"), result.failure
    assert result.actions >= 1 and len(result.perception_ms) >= 1
    assert result.verdict is not None and result.verdict.goal_total >= 1
    env = cache["env"].unwrapped
    assert env.sensor.name == "noisy" and env.domain_randomization
    (perceiver,) = cache["perceivers"].values()
    assert not perceiver.translator.privileged and not env.sensor.exact  # the sensor brings its noise
