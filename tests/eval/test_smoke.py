"""End to end: the smoke protocol through the real runner, simulator and report (CI runs it).

One trial per policy instead of the protocol's two keeps it to a few minutes on 2 CPU
cores; everything else (task, robot, policies and their config file, objects, budget)
is eval/smoke.yaml's own.
"""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.protocol_parts import VideoEntry
from nesy_maniskill.eval.store import DB_NAME, ResultStore
from nesy_maniskill.jobs.eval import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_smoke_protocol_end_to_end(tmp_path, capsys):
    protocol = replace(Protocol.load(ROOT / "eval" / "smoke.yaml"), trials=1,
                       videos=(VideoEntry(policy="symbolic-threshold", trial=0),))
    protocol.save(tmp_path / "smoke1.yaml")
    out = tmp_path / "run"
    assert main(["--protocol", str(tmp_path / "smoke1.yaml"), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "wall time" in printed and "nesy-noinfo" in printed

    with ResultStore(out / DB_NAME) as store:
        rows = store.rows()
    assert sorted(r.policy for r in rows) == sorted(protocol.labels())
    for r in rows:
        assert r.error is None, r.error  # a genuine crash of the loop shows its traceback here
        assert 0 <= r.info_actions <= r.actions <= protocol.max_actions
        assert len(r.plan_ms) == len(r.decisions) >= 1
        assert len(r.perception_ms) >= 1 and r.wall_s > 0
        assert r.success or r.failure
        v = r.verdict  # the env's verdict, in its own columns
        assert v is not None and v.success_at_end == r.success and v.goal_total >= 1
        assert v.success_at_end <= v.success_once and (v.goal_atoms == v.goal_total) >= r.success
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["rows"]) == 4 and len(summary["comparisons"]) == 3
    assert {"success.png", "actions.png", "pipeline.png"} <= {p.name for p in (out / "figures").iterdir()}
    assert len(list((out / "frames").glob("*.npz"))) == 4  # trial 0 of each policy keeps its first frame

    videos = list((out / "videos").rglob("*.mp4"))  # ManiSkill's RecordEpisode saw the skills' steps
    assert len(videos) == 1 and "symbolic-threshold" in videos[0].name and videos[0].stat().st_size > 10_000

    again = evaluate(protocol, out, workers=0, progress=False, report=False)
    assert again.ran == 0 and again.skipped == 4
