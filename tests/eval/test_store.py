import dataclasses
import gzip
import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import episode_fns
import pytest
import yaml
from episode_fns import expected_actions, expected_success, expected_verdict, make_protocol

from nesy_maniskill.errors import UserError
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.identity import job_hashes
from nesy_maniskill.eval.protocol import Protocol, config_hash_of
from nesy_maniskill.eval.protocol_parts import ProtocolError
from nesy_maniskill.eval.report import build_report
from nesy_maniskill.eval.store import DB_NAME, PROTOCOL_NAME, ResultStore, load_run

ROOT = Path(__file__).resolve().parents[2]


def stored(out: Path):
    with ResultStore(out / DB_NAME) as store:
        return store.rows()


def run(protocol, out, fn=episode_fns.scripted, **kw):
    return evaluate(protocol, out, workers=0, episode_fn=fn, progress=False, report=False, **kw)


def test_rows_hold_every_field(tmp_path, protocol):
    result = run(protocol, tmp_path)
    rows = stored(tmp_path)
    assert result.ran == len(rows) == 24 and result.errors == 0
    by_job = {j.key: j for j in protocol.jobs()}
    assert set(by_job) == {r.key for r in rows}
    for r in rows:
        spec = by_job[r.key].spec
        assert r.success == expected_success(spec) and r.actions == expected_actions(spec)
        assert r.info_actions == (r.policy == "nesy") and r.policy_name == r.policy
        assert len(r.plan_ms) == r.actions and r.perception_ms == [5.0] * (r.actions + 1)
        assert r.failure == (None if r.success else "budget") and r.error is None
        assert r.verdict == expected_verdict(spec)
        assert r.config_hash == protocol.config_hash and r.trial == r.seed
        assert set(r.versions) == {"nesy_maniskill", "mani_skill", "sapien", "torch", "numpy", "python", "git_commit"}
        assert r.object_set == "primitive"
        assert r.spec["task"] == r.task and r.spec["object_set"] == "primitive"
        info = r.decisions[0]["info"]
        assert info["belief"]["objects"] == ["a", "b", "c"] and info["truth"]["atoms"] == ["On(a, b)"]
        assert info["array"] == [0, 1]
    assert (tmp_path / PROTOCOL_NAME).is_file()


def test_rerun_resumes_and_skips_finished(tmp_path, protocol):
    run(protocol, tmp_path)
    first = {r.key: r.finished_at for r in stored(tmp_path)}
    again = run(protocol, tmp_path)
    assert again.ran == 0 and again.skipped == 24
    assert {r.key: r.finished_at for r in stored(tmp_path)} == first


def test_crash_becomes_error_row_and_run_continues(tmp_path, protocol):
    result = run(protocol, tmp_path, episode_fns.crash_on_seed_1)
    rows = stored(tmp_path)
    errors = [r for r in rows if r.error is not None]
    assert len(rows) == 24 and result.errors == len(errors) == 4  # seed 1 of nesy in 4 cells
    for r in errors:
        assert r.seed == 1 and r.policy == "nesy" and not r.success
        assert r.failure.startswith("error: RuntimeError: scripted crash in")
        assert "Traceback (most recent call last)" in r.error and "crash_on_seed_1" in r.error
    # crashed episodes count as finished; --retry-errors runs them again
    assert run(protocol, tmp_path).ran == 0
    assert run(protocol, tmp_path, retry_errors=True).ran == 4
    assert all(r.error is None for r in stored(tmp_path))


def test_wrong_return_type_is_an_error_row(tmp_path):
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], policies=["nesy"], trials=1)
    run(p, tmp_path, episode_fns.wrong_type)
    (row,) = stored(tmp_path)
    assert row.failure == "error: TypeError: episode function returned dict, not EpisodeResult"


def test_kill_loses_no_finished_row(tmp_path, protocol):
    """A run killed outright (os._exit in the 7th episode) keeps its first six rows."""
    code = (
        "import episode_fns\n"
        "from nesy_maniskill.eval.evaluate import evaluate\n"
        f"evaluate(episode_fns.make_protocol(), {str(tmp_path)!r}, workers=0, "
        "episode_fn=episode_fns.exit_on_call(7), progress=False, report=False)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(episode_fns.__file__).parent)}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert proc.returncode == 9, proc.stderr
    before = {r.key: r.finished_at for r in stored(tmp_path)}
    first_six = [j.key for j in protocol.jobs()][:6]  # one worker runs the first cell in order
    assert sorted(before) == sorted(first_six)
    resumed = run(protocol, tmp_path)
    assert resumed.skipped == 6 and resumed.ran == 18
    rows = stored(tmp_path)
    assert len(rows) == 24 and all(r.error is None for r in rows)
    assert {r.key: r.finished_at for r in rows if r.key in before} == before


def test_ctrl_c_stops_the_run_and_keeps_rows(tmp_path, protocol):
    with pytest.raises(KeyboardInterrupt):
        run(protocol, tmp_path, episode_fns.interrupt_on_call(4))
    assert len(stored(tmp_path)) == 3  # the interrupted episode is not an error row
    assert run(protocol, tmp_path).ran == 21


def test_a_policy_added_to_the_protocol_runs_only_its_episodes(tmp_path, protocol, capsys):
    run(protocol, tmp_path)
    first = {r.key: r.finished_at for r in stored(tmp_path)}
    old_yaml = (tmp_path / PROTOCOL_NAME).read_text()
    bigger = make_protocol(policies=["nesy", "symbolic-threshold", "nesy-noinfo"])
    result = run(bigger, tmp_path)
    assert result.ran == 12 and result.skipped == 24  # nesy-noinfo's 4 cells x 3 seeds
    rows = stored(tmp_path)
    assert {r.key: r.finished_at for r in rows if r.key in first} == first  # not rerun
    assert sorted({r.policy for r in rows if r.key not in first}) == ["nesy-noinfo"]
    assert (tmp_path / f"protocol.{protocol.config_hash}.yaml").read_text() == old_yaml
    assert Protocol.load(tmp_path / PROTOCOL_NAME).config_hash == bigger.config_hash
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "policies: added nesy-noinfo" in line and "24 of 24 stored episodes still count" in line
    assert "12 of its 36 episodes are to run" in line
    assert run(bigger, tmp_path).ran == 0
    assert len(build_report(tmp_path).summary["rows"]) == 12  # 4 cells x 3 policies


def test_retuned_settings_rerun_that_policy_and_keep_the_old_rows_uncounted(tmp_path, protocol, capsys):
    run(protocol, tmp_path, episode_fns.crash_on_seed_1)
    retuned = make_protocol(policies=["nesy", {"name": "symbolic-threshold", "settings": {"max_retries": 1}}])
    result = run(retuned, tmp_path)
    assert result.ran == 12 and result.skipped == 12  # symbolic-threshold only; nesy's crashes still count
    assert "policies: changed symbolic-threshold" in capsys.readouterr().err
    assert len(stored(tmp_path)) == 36  # nothing written is lost
    loaded = load_run(tmp_path)
    rows = loaded.rows
    assert len(rows) == 24 and loaded.others == 12 and loaded.protocol == retuned
    assert {r.spec["policy_config"]["max_retries"] for r in rows if r.policy == "symbolic-threshold"} == {1}
    assert {r.key for r in rows} == {j.key for j in retuned.jobs()}
    build_report(tmp_path)
    assert "12 stored episodes are of other settings and not counted." in (tmp_path / "report.md").read_text()
    assert run(retuned, tmp_path, retry_errors=True).ran == 4  # nesy's crashed seed 1, nothing else
    assert run(protocol, tmp_path).ran == 0  # back to the first settings: their rows count again
    assert run(make_protocol(trials=4), tmp_path).ran == 8  # one more seed
    # execution-only fields change nothing
    before = sorted(p.name for p in tmp_path.glob("protocol*.yaml"))
    assert run(make_protocol(trials=4, workers=3, description="resumed"), tmp_path).ran == 0
    assert sorted(p.name for p in tmp_path.glob("protocol*.yaml")) == before


def test_a_run_folder_that_makes_no_sense_is_refused(tmp_path, protocol):
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match=r"--out .*file is a file"):
        run(protocol, tmp_path / "file")
    (tmp_path / "dir" / PROTOCOL_NAME).mkdir(parents=True)
    with pytest.raises(UserError, match=r"protocol.yaml is not a file"):
        run(protocol, tmp_path / "dir")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / PROTOCOL_NAME).write_text("[1, 2")
    with pytest.raises(ProtocolError, match=r"protocol.yaml is not valid YAML"):
        run(protocol, tmp_path / "bad")


def test_chosen_episodes_get_a_video_folder(tmp_path):
    p = make_protocol(videos=[{"task": "clear_stack", "robot": "ur5", "policy": "nesy", "trial": 1}])
    result = run(p, tmp_path / "a", episode_fns.note_video_dir)
    assert result.missing_videos == []
    assert [d.name for d in (tmp_path / "a" / "videos").iterdir()] == ["clear_stack-ur5-nesy-seed1"]
    ignored = run(p, tmp_path / "b")  # an episode function that records nothing is reported
    assert ignored.missing_videos == [str(tmp_path / "b" / "videos" / "clear_stack-ur5-nesy-seed1")]


OLD_SCHEMA = """
CREATE TABLE episodes (
    id INTEGER PRIMARY KEY,
    task TEXT NOT NULL, robot TEXT NOT NULL, policy TEXT NOT NULL, policy_name TEXT NOT NULL,
    trial INTEGER NOT NULL, seed INTEGER NOT NULL, success INTEGER NOT NULL,
    actions INTEGER NOT NULL, info_actions INTEGER NOT NULL,
    plan_ms TEXT NOT NULL, perception_ms TEXT NOT NULL, wall_s REAL NOT NULL,
    failure TEXT, error TEXT, versions TEXT NOT NULL, config_hash TEXT NOT NULL,
    decisions TEXT NOT NULL, spec TEXT NOT NULL, finished_at TEXT NOT NULL,
    UNIQUE (task, robot, policy, seed, config_hash)
);
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""
"""The store's schema before the verdict columns (commit 518ca7d and earlier)."""
SPEC_FIELDS_ADDED = ("sensor", "domain_randomization", "camera_size")
"""EpisodeSpec fields that old stores' specs lack (their defaults are what those runs ran)."""


def _old_failure(row) -> str | None:
    """A failed row's reason as old runs wrote it: the verdict appended in brackets."""
    v = row.verdict
    if row.success or v is None:
        return row.failure
    return f"{row.failure} [goal atoms {v.goal_atoms}/{v.goal_total}, static {v.static}, holding {not v.hand_empty}]"


def _write_old_store(path: Path, rows, meta: dict) -> None:
    db = sqlite3.connect(path)
    db.executescript(OLD_SCHEMA)
    cols = ("task", "robot", "policy", "policy_name", "trial", "seed", "success", "actions", "info_actions",
            "plan_ms", "perception_ms", "wall_s", "failure", "error", "versions", "config_hash", "decisions",
            "spec", "finished_at")
    for r in rows:
        values = {c: getattr(r, c) for c in cols}
        values["spec"] = {k: v for k, v in r.spec.items() if k not in SPEC_FIELDS_ADDED}
        for c in ("plan_ms", "perception_ms", "versions", "decisions", "spec"):
            values[c] = json.dumps(values[c])
        values["failure"] = _old_failure(r)
        db.execute(f"INSERT INTO episodes ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                   [values[c] for c in cols])
    for key, value in meta.items():
        db.execute("INSERT INTO meta VALUES (?, ?)", (key, json.dumps(value)))
    db.commit()
    db.close()


def test_an_old_format_run_folder_is_migrated_resumes_and_reports(tmp_path, protocol):
    run(protocol, tmp_path / "new", episode_fns.crash_on_seed_1)
    new = stored(tmp_path / "new")
    old_dir = tmp_path / "old"
    old_dir.mkdir()
    (old_dir / PROTOCOL_NAME).write_text((tmp_path / "new" / PROTOCOL_NAME).read_text())
    with ResultStore(tmp_path / "new" / DB_NAME) as store:
        meta = {"protocol": store.meta("protocol"), "config_hash": store.meta("config_hash")}
    _write_old_store(old_dir / DB_NAME, new, meta)
    assert any("[goal atoms" in str(_old_failure(r)) for r in new)

    migrated = stored(old_dir)
    assert [r.key for r in migrated] == [r.key for r in new]
    for old, ref in zip(migrated, new, strict=True):
        assert old.failure == ref.failure  # the verdict is cut from the reason ...
        if ref.success or ref.error is not None:
            assert old.verdict is None  # ... which old rows carried only for failures
        else:  # ... and parsed into the columns; whether the goal held once was not measured
            assert old.verdict == dataclasses.replace(ref.verdict, success_once=None)
    assert stored(old_dir) == migrated  # migrated once: opening again changes nothing
    assert "camera_size" not in migrated[0].spec  # the spec hash gave it its default ...
    assert [r.spec_hash for r in migrated] == [r.spec_hash for r in new]  # ... as the new rows have
    db = sqlite3.connect(old_dir / DB_NAME)  # and the column holds them
    assert db.execute("SELECT COUNT(*) FROM episodes WHERE spec_hash IS NULL").fetchone() == (0,)
    # hashes taken under an older scheme (EpisodeSpec since gained a field) are taken again
    with db:
        db.execute("UPDATE episodes SET spec_hash = 'stale'")
        db.execute("UPDATE meta SET value = '{}' WHERE key = 'spec_hash_scheme'")
    db.close()
    assert [r.spec_hash for r in stored(old_dir)] == [r.spec_hash for r in new]

    assert run(protocol, old_dir).ran == 0  # resumes: every stored episode counts as finished
    report = build_report(old_dir)
    assert [c.success_rate for c in report.cells] == [c.success_rate for c in build_report(tmp_path / "new").cells]
    md = (old_dir / "report.md").read_text()
    assert "| simple_stack | panda | nesy | budget (not static) | 1 |" in md
    assert "| simple_stack | panda | symbolic-threshold | budget (goal false) | 1 |" in md
    assert "| simple_stack | panda | nesy | 1 | - | 0 % | 100 % |" in md  # success once: not measured
    unscored = sum(r.success for r in new)
    assert f"{unscored} episodes that ran have no verdict" in md


COMMITTED = sorted((ROOT / "docs" / "results").glob(f"*/{PROTOCOL_NAME}"))


def test_there_are_committed_run_folders():
    assert len(COMMITTED) >= 5


@pytest.mark.parametrize("saved", COMMITTED, ids=lambda p: p.parent.name)
def test_every_committed_run_folders_protocol_reads_back_and_counts_its_store(saved, tmp_path):
    """docs/results' run folders are read as a report reads them: their protocol as stored,
    parsed, gives back the same protocol (so the same config hash) and the jobs whose spec
    hashes count every stored episode."""
    data = yaml.safe_load(saved.read_text())
    protocol = Protocol.from_stored(data, source=str(saved))
    assert protocol.to_dict() == data and protocol.config_hash == config_hash_of(data)
    packed = saved.parent / f"{DB_NAME}.gz"
    if not packed.is_file():
        return
    (tmp_path / DB_NAME).write_bytes(gzip.decompress(packed.read_bytes()))
    with ResultStore(tmp_path / DB_NAME) as store:
        assert store.meta("protocol") == data
        assert store.count(job_hashes(protocol.jobs())) == store.count() == len(protocol.jobs())


def test_a_stored_protocol_is_read_as_it_ran_not_as_this_code_would_resolve_it():
    """Stored names and settings are taken as stored, not checked against this code's
    registries (a plug-in since uninstalled) or resolved again; the form is still checked."""
    data = make_protocol().to_dict()
    gone = {**data, "policies": [*data["policies"], {"name": "gone-plugin", "label": "gone", "settings": {"depth": 3}}],
            "translator": {"name": "gone-translator", "settings": {"k": 1}}, "sensor": "gone-sensor"}
    with pytest.raises(ProtocolError, match="unknown policy 'gone-plugin'"):
        Protocol.from_dict(gone)
    protocol = Protocol.from_stored(gone)
    assert protocol.to_dict() == gone and protocol.labels()[-1] == "gone"
    assert (protocol.translator.name, dict(protocol.translator.settings), protocol.sensor) == (
        "gone-translator", {"k": 1}, "gone-sensor")
    # the settings a policy ran with are kept, not re-resolved (symbolic-threshold fixes tau_plan at 0.5)
    entry = {"name": "symbolic-threshold", "label": "old", "settings": {"tau_plan": 0.7}}
    assert dict(Protocol.from_stored({**data, "policies": [entry]}).policies[0].settings) == {"tau_plan": 0.7}
    assert dict(Protocol.from_dict({**data, "policies": [entry]}).policies[0].settings)["tau_plan"] == 0.5
    with pytest.raises(ProtocolError, match="trials must be an integer"):
        Protocol.from_stored({**data, "trials": "three"})


def test_a_run_folder_listing_a_plugin_not_installed_here_still_reports(tmp_path):
    """The report reads the stored protocol as it ran: the rows of the policies still here
    count and report, the plug-in's label stays in the protocol."""
    run(make_protocol(), tmp_path)
    with ResultStore(tmp_path / DB_NAME) as store:
        data = store.meta("protocol")
        gone = {**data, "policies": [*data["policies"], {"name": "gone-plugin", "label": "gone", "settings": {"depth": 3}}]}
        store.set_meta("protocol", gone)
    loaded = load_run(tmp_path)
    assert loaded.protocol == Protocol.from_stored(gone) and loaded.protocol.labels()[-1] == "gone"
    assert len(loaded.rows) == 24 and loaded.others == 0
    build_report(tmp_path)
    assert "24 of 36 episodes stored" in (tmp_path / "report.md").read_text()


def test_a_stored_protocol_of_a_form_this_code_cannot_read_counts_its_config_hash(tmp_path):
    run(make_protocol(), tmp_path)
    with ResultStore(tmp_path / DB_NAME) as store:
        store.set_meta("protocol", {**store.meta("protocol"), "renamed_key": 1})
    loaded = load_run(tmp_path)
    assert loaded.protocol is None and len(loaded.rows) == 24 and loaded.others == 0


REPORTED = sorted((ROOT / "docs" / "results").glob("*/summary.json"))


@pytest.mark.parametrize("summary", REPORTED, ids=lambda p: p.parent.name)
def test_every_committed_reports_protocol_reads_back(summary):
    """The committed reports without a store keep their protocol in summary.json: it reads
    back as stored too, the same protocol."""
    data = json.loads(summary.read_text()).get("protocol")
    if data:
        assert Protocol.from_stored(data, source=str(summary)).to_dict() == data
