import json
from dataclasses import replace

import pytest

from nesy_maniskill.eval.episode import EpisodeSpec
from nesy_maniskill.eval.identity import STORED_FIELDS, spec_hash, spec_to_json, stored_spec_hash
from nesy_maniskill.eval.settings import freeze_settings
from nesy_maniskill.tasks.config import EnvConfig

SPEC = EpisodeSpec(task="simple_stack", env=EnvConfig("simple_stack"), policy="pomcp", seed=7, translator="rgbd",
                   policy_config=freeze_settings({"sims": 100, "model": {"pick_fail": 0.01, "step_cost": 1.0}}))

PINNED = {
    "e225846d511d5eac": EpisodeSpec(task="simple_stack", env=EnvConfig("simple_stack"), policy="nesy", seed=0),
    "cfa9616d43450d30": EpisodeSpec(
        task="complex_stack", policy="pomcp", seed=7, translator="rgbd", max_actions=30,
        env=EnvConfig("simple_stack", robot="ur5", object_set="primitive", num_objects=5,
                      goal_template="On(A,B), On(C,D)"),
        policy_config=(("num_simulations", 64),), translator_config=(("logit_std", 2.0),),
    ),
    "f8dbaba629d01990": EpisodeSpec(
        task="deep_stack@noisy-112", policy="symbolic-threshold", seed=3,
        env=EnvConfig("deep_stack", robot="panda_wristcam", object_set="ycb", num_objects=(4, 7), sensor="noisy",
                      domain_randomization=True, camera_size=112),
    ),
    "348f2f0f6e731d1d": EpisodeSpec(
        task="clear_stack", env=EnvConfig("clear_stack", sensor="stereo", domain_randomization=True),
        policy="nesy", seed=11,
    ),
}
"""Specs and their hashes as the code computed them before specs held an EnvConfig
(commit 1c281fa, where the world's fields were the spec's own): stored runs keep counting."""


@pytest.mark.parametrize("digest", list(PINNED))
def test_a_specs_hash_is_what_it_was_before_the_world_became_one_value(digest):
    spec = PINNED[digest]
    assert spec_hash(spec) == digest
    stored = json.loads(json.dumps(spec_to_json(spec)))
    assert list(stored) == list(STORED_FIELDS)  # the flat keys stores hold
    assert stored["env_task"] == (None if spec.task == spec.env.task else spec.env.task)


def test_the_hash_is_the_stored_specs_and_stable():
    digest = spec_hash(SPEC)
    assert len(digest) == 16 and int(digest, 16) >= 0
    assert stored_spec_hash(json.loads(json.dumps(spec_to_json(SPEC)))) == digest  # as the store reads it back
    assert spec_hash(replace(SPEC)) == digest


@pytest.mark.parametrize("change", [
    {"seed": 8}, {"env": EnvConfig("simple_stack", camera_size=112)}, {"env": EnvConfig("simple_stack", sensor="noisy")},
    {"env": EnvConfig("simple_stack", wrist_camera_size=64)}, {"translator_config": freeze_settings({"x": 1})},
    {"policy_config": freeze_settings({"sims": 100, "model": {"pick_fail": 0.02, "step_cost": 1.0}})},
])
def test_every_field_nested_settings_included_changes_the_hash(change):
    assert spec_hash(replace(SPEC, **change)) != spec_hash(SPEC)


def test_a_field_missing_from_an_old_stored_spec_takes_its_default():
    stored = spec_to_json(SPEC)
    assert "wrist_camera_size" not in stored  # stored only where set
    old = {k: v for k, v in stored.items() if k not in ("camera_size", "sensor", "env_task")}
    assert stored_spec_hash(old) == spec_hash(SPEC)
    assert stored_spec_hash({**old, "retired_field": 3}) == spec_hash(SPEC)
    assert stored_spec_hash({**old, "camera_size": 112}) != spec_hash(SPEC)
    with pytest.raises(ValueError, match=r"lacks the field\(s\) \['seed'\]"):
        stored_spec_hash({k: v for k, v in stored.items() if k != "seed"})
