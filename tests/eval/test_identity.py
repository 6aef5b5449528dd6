import json
from dataclasses import replace

import pytest

from nesy_maniskill.eval.episode import EpisodeSpec
from nesy_maniskill.eval.identity import spec_hash, spec_to_json, stored_spec_hash
from nesy_maniskill.eval.settings import freeze_settings

SPEC = EpisodeSpec(task="simple_stack", robot="panda", policy="pomcp", seed=7, translator="rgbd",
                   policy_config=freeze_settings({"sims": 100, "model": {"pick_fail": 0.01, "step_cost": 1.0}}))


def test_the_hash_is_the_stored_specs_and_stable():
    digest = spec_hash(SPEC)
    assert len(digest) == 16 and int(digest, 16) >= 0
    assert stored_spec_hash(json.loads(json.dumps(spec_to_json(SPEC)))) == digest  # as the store reads it back
    assert spec_hash(replace(SPEC)) == digest


@pytest.mark.parametrize("change", [
    {"seed": 8}, {"camera_size": 112}, {"sensor": "noisy"}, {"translator_config": freeze_settings({"x": 1})},
    {"policy_config": freeze_settings({"sims": 100, "model": {"pick_fail": 0.02, "step_cost": 1.0}})},
])
def test_every_field_nested_settings_included_changes_the_hash(change):
    assert spec_hash(replace(SPEC, **change)) != spec_hash(SPEC)


def test_a_field_missing_from_an_old_stored_spec_takes_its_default():
    stored = spec_to_json(SPEC)
    old = {k: v for k, v in stored.items() if k not in ("camera_size", "sensor", "env_task")}
    assert stored_spec_hash(old) == spec_hash(SPEC)
    assert stored_spec_hash({**old, "retired_field": 3}) == spec_hash(SPEC)
    assert stored_spec_hash({**old, "camera_size": 112}) != spec_hash(SPEC)
    with pytest.raises(ValueError, match=r"lacks the field\(s\) \['seed'\]"):
        stored_spec_hash({k: v for k, v in stored.items() if k != "seed"})
