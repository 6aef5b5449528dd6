"""Provenance of a run: the realised object set in the hash and rows, the commit in each
row's versions, old stores migrated, and a warning when one run mixes commits."""

import json
import sqlite3

import episode_fns
import pytest
import yaml
from episode_fns import make_protocol

from nesy_maniskill.eval import report as report_mod
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.protocol import Protocol, ProtocolError
from nesy_maniskill.eval.provenance import COMMIT_KEY, git_commit, mixed_commits_warning, realise
from nesy_maniskill.eval.store import DB_NAME, PROTOCOL_NAME, ResultStore, load_run
from nesy_maniskill.jobs.report import main as report_main
from nesy_maniskill.tasks import assets

pytestmark = pytest.mark.filterwarnings("ignore:YCB models not found")


def run(protocol, out, **kw):
    return evaluate(protocol, out, workers=0, episode_fn=episode_fns.scripted, progress=False, **kw)


def without_ycb(monkeypatch):
    monkeypatch.setattr(assets, "ycb_available", lambda: False)


def test_realising_auto_fixes_the_set_in_specs_and_hash(monkeypatch):
    auto = make_protocol(object_set="auto")
    without_ycb(monkeypatch)
    prim = realise(auto)
    assert prim.realised_object_set == "primitive"
    assert {j.spec.env.object_set for j in prim.jobs()} == {"primitive"}
    monkeypatch.setattr(assets, "ycb_available", lambda: True)
    ycb = realise(auto)
    assert {j.spec.env.object_set for j in ycb.jobs()} == {"ycb"}
    assert len({auto.config_hash, prim.config_hash, ycb.config_hash}) == 3
    assert "realised_object_set: 'primitive' -> 'ycb'" in prim.differences(ycb)


def test_a_named_set_keeps_its_config_hash():
    """Protocols that name their set (the paper's: ycb) resume runs from before realising."""
    named = make_protocol(object_set="primitive")
    assert realise(named).config_hash == named.config_hash
    assert "realised_object_set" not in realise(named).to_dict()


def test_a_run_started_without_ycb_is_not_resumed_with_it(tmp_path, monkeypatch, capsys):
    without_ycb(monkeypatch)
    first = run(make_protocol(object_set="auto"), tmp_path, report=False)
    assert first.ran == 24
    saved = yaml.safe_load((tmp_path / PROTOCOL_NAME).read_text())
    assert saved["object_set"] == "auto" and saved["realised_object_set"] == "primitive"
    assert Protocol.load(tmp_path / PROTOCOL_NAME).config_hash == realise(make_protocol(object_set="auto")).config_hash
    assert run(make_protocol(object_set="auto"), tmp_path, report=False).ran == 0  # same machine resumes
    monkeypatch.setattr(assets, "ycb_available", lambda: True)
    with_ycb = run(make_protocol(object_set="auto"), tmp_path, report=False)
    assert with_ycb.ran == 24 and with_ycb.skipped == 0  # no primitive-set row counts for YCB scenes
    assert "(realised_object_set: 'primitive' -> 'ycb'); 0 of 24 stored episodes still count" in capsys.readouterr().err


def test_object_set_ycb_without_the_models_is_a_protocol_error(monkeypatch):
    without_ycb(monkeypatch)
    with pytest.raises(ProtocolError, match=r"object_set='ycb' but the YCB models are not installed"):
        realise(make_protocol(object_set="ycb"))


def test_realised_set_in_a_protocol_file_must_fit_its_object_set():
    data = {"name": "x", "tasks": ["simple_stack"], "robots": ["panda"], "policies": ["nesy"], "trials": 1}
    assert Protocol.from_dict({**data, "realised_object_set": "ycb"}).realised_object_set == "ycb"
    with pytest.raises(ProtocolError, match="realised_object_set"):
        Protocol.from_dict({**data, "object_set": "primitive", "realised_object_set": "ycb"})


def test_rows_record_object_set_versions_and_commit(tmp_path):
    run(make_protocol(), tmp_path, report=False)
    with ResultStore(tmp_path / DB_NAME) as store:
        rows = store.rows()
    assert {r.object_set for r in rows} == {"primitive"}
    for r in rows:
        assert {"nesy_maniskill", "mani_skill", "sapien", "torch", "numpy", "python"} <= set(r.versions)
        assert r.versions[COMMIT_KEY] == git_commit()
    assert git_commit() == "unknown" or len(git_commit().split("+")[0]) == 40


def test_an_old_store_without_the_new_columns_still_opens_and_reports(tmp_path):
    run(make_protocol(), tmp_path, report=False)
    db = sqlite3.connect(tmp_path / DB_NAME)
    db.execute("ALTER TABLE episodes DROP COLUMN object_set")  # as written before this column
    db.commit()
    db.close()
    loaded = load_run(tmp_path)
    assert len(loaded.rows) == 24 and {r.object_set for r in loaded.rows} == {""} and loaded.protocol.name == "unit"
    rep = report_mod.build_report(tmp_path)
    assert sum(c.trials for c in rep.cells) == 24


def test_the_report_warns_when_a_run_mixes_commits(tmp_path, capsys):
    run(make_protocol(), tmp_path)
    assert "warnings" not in json.loads((tmp_path / "summary.json").read_text())
    db = sqlite3.connect(tmp_path / DB_NAME)
    (rid, versions), = db.execute("SELECT id, versions FROM episodes ORDER BY id LIMIT 1")
    db.execute("UPDATE episodes SET versions = ? WHERE id = ?",
               (json.dumps({**json.loads(versions), COMMIT_KEY: "0" * 40}), rid))
    db.commit()
    db.close()
    assert report_main([str(tmp_path)]) == 0
    assert "mixes code from 2 commits" in capsys.readouterr().err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["warnings"] and "000000000000" in summary["warnings"][0]
    assert "mixes code from 2 commits" in (tmp_path / "report.md").read_text()


def test_mixed_commit_warning_needs_two_commits():
    assert mixed_commits_warning(["a" * 40] * 3) is None
    assert mixed_commits_warning([]) is None
    assert "2 commits" in mixed_commits_warning(["a" * 40, "b" * 40 + "+dirty"])
    assert "bbbbbbbbbbbb+dirty" in mixed_commits_warning(["a" * 40, "b" * 40 + "+dirty"])
