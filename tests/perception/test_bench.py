"""The perception benchmark end to end on a few scenes of the shared env."""

from __future__ import annotations

import json

import pytest

from nesy_maniskill.perception import bench

ENTRY_KEYS = {
    "overall",
    "per_relation",
    "per_object_count",
    "ece",
    "mce",
    "brier",
    "ece_before_calibration",
    "mrf_energy_decrease",
    "ms_per_translation",
    "identity_accuracy",
    "privileged",
}


def test_bench_writes_the_documented_layout(primitive_env, tmp_path, capsys):
    path = tmp_path / "perception.json"
    argv = [
        "--scenes",
        "2",
        "--translators",
        "geometric,oracle",
        "--task",
        "simple_stack",
        "--json",
        str(path),
    ]
    assert bench.main(argv, envs={"simple_stack": primitive_env}) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "geometric" in out
    data = json.loads(path.read_text())
    assert set(data["translators"]) == {"geometric", "oracle"}
    for entry in data["translators"].values():
        assert set(entry) == ENTRY_KEYS
        assert set(entry["per_relation"]) == {"On", "LeftOf", "CloseTo", "Clear", "Touching"}
        assert set(entry["per_object_count"]) == {"3-4", "5-6", "7-10"}
        for scores in [
            entry["overall"],
            *entry["per_relation"].values(),
            *entry["per_object_count"].values(),
        ]:
            assert set(scores) == {"precision", "recall", "f1"}
            assert all(0.0 <= v <= 1.0 for v in scores.values())
        assert entry["ms_per_translation"] > 0
    assert data["settings"]["sensor"] == "ideal" and data["settings"]["domain_randomization"] is False
    oracle = data["translators"]["oracle"]
    assert oracle["privileged"] is True and oracle["identity_accuracy"] == 1.0
    assert "sensor ideal" in out
    assert oracle["overall"]["f1"] == 1.0 and oracle["ece"] < 1e-3
    assert data["extras"]["oracle"]["position_error_m"]["mean"] < 1e-4


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--translators", "geometric,magic"], "unknown translator"),
        (["--calibration-split", "1.0"], "calibration-split"),
        (["--scenes", "1"], "at least 2"),
        (["--sensor", "lidar"], "invalid choice"),
    ],
)
def test_bench_refuses_bad_flags(argv, message, capsys):
    with pytest.raises(SystemExit):
        bench.main(argv)
    assert message in capsys.readouterr().err


def test_scene_seeds_work_for_any_root_seed():
    """``bench perception --seed 777000`` died: 1e6 * (seed + 1) + counter passed 2**32."""
    from nesy_maniskill.perception.bench_scenes import scene_seed
    from nesy_maniskill.seeding import RESET_SEED_LIMIT

    for root in (0, 777000, 2**32, 2**40):
        seeds = [scene_seed(root, counter) for counter in range(1, 200)]
        assert all(0 <= s < RESET_SEED_LIMIT for s in seeds)
        assert len(set(seeds)) == len(seeds)
    assert scene_seed(777000, 1) != scene_seed(777001, 1)
