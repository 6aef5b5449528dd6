"""The skills benchmark's perception options and its per-action report."""

import json
import os

os.environ.setdefault("MS_ASSET_DIR", "/work/shared/maniskill_assets")
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import pytest  # noqa: E402

from nesy_maniskill.eval.protocol import Protocol  # noqa: E402
from nesy_maniskill.jobs.bench.skills import (  # noqa: E402
    LEVELS_PROTOCOL,
    CallRecord,
    EpisodeRecord,
    action_rows,
    main,
    protocol_levels,
)


def test_sensor_levels_are_the_degradation_protocols():
    levels = protocol_levels()
    assert list(levels) == ["ideal", "noisy", "stereo", "noisy-112"]
    assert levels == {lv.name: lv for lv in Protocol.load(LEVELS_PROTOCOL).sensor_levels}
    assert levels["noisy-112"].camera_size == 112 and levels["noisy-112"].domain_randomization


@pytest.mark.parametrize(("option", "name", "valid"), [
    ("--sensor", "foggy", "'noisy-112'"),
    ("--translator", "clairvoyant", "'rgbd'"),
])
def test_unknown_level_or_translator_is_one_line_naming_the_choices(capsys, option, name, valid):
    with pytest.raises(SystemExit) as exit_:
        main([option, name])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert repr(name) in err and "valid choices" in err and valid in err


def test_action_rows_count_attempts_successes_and_reasons_per_kind():
    episodes = [
        EpisodeRecord(0, True, [CallRecord("pick", True, None, 10, 0.1), CallRecord("place", True, None, 10, 0.1)]),
        EpisodeRecord(1, False, [CallRecord("pick", False, "grasp_missed", 5, 0.1),
                                 CallRecord("pick", False, "grasp_missed", 5, 0.1),
                                 CallRecord("pick", False, "no_estimate", 0, 0.0)]),
    ]
    pick, place = action_rows("panda", episodes)  # no push attempted: no push row
    assert (pick.action, pick.attempts, pick.ok, pick.reasons) == ("pick", 4, 1, {"grasp_missed": 2, "no_estimate": 1})
    assert pick.share == pytest.approx(0.25)
    assert (place.action, place.attempts, place.ok, place.share, place.reasons) == ("place", 1, 1, 1.0, {})


@pytest.mark.slow
def test_a_perceived_run_reports_rows_per_action(tmp_path, capsys):
    path = tmp_path / "skills.json"
    assert main(["--seeds", "1", "--robots", "panda", "--tasks", "simple_stack", "--object-set", "primitive",
                 "--translator", "rgbd", "--sensor", "noisy", "--max-moves", "2", "--json", str(path)]) == 0
    assert "attempts" in capsys.readouterr().out
    out = json.loads(path.read_text())
    assert out["settings"]["translator"] == "rgbd" and out["settings"]["sensor"] == "noisy"
    assert out["settings"]["level"] == {"sensor": "noisy", "domain_randomization": True, "camera_size": 224}
    rows = out["rows"]
    assert rows and rows[0]["action"] == "pick" and {r["robot"] for r in rows} == {"panda"}
    for row in rows:
        assert {"robot", "action", "attempts", "ok", "reasons"} <= set(row)
        assert row["attempts"] >= 1 and 0 <= row["ok"] <= row["attempts"]
        assert sum(row["reasons"].values()) == row["attempts"] - row["ok"]
    assert out["tasks"][0]["task"] == "simple_stack"
