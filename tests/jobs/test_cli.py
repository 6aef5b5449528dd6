"""The command line: fast help, and every mistake a new user makes answered in one line.

Each bad input must end with exit status 2, one ``error: ...`` line on stderr naming the
problem (and the valid choices), and nothing written; Ctrl-C ends with one line and 130.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from nesy_maniskill.jobs.cli import BENCHMARKS, COMMANDS, main, plain

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "mani_skill", "sapien", "scipy.stats", "matplotlib")
LIGHT_HELP = [[], ["eval"], ["report"], ["theory"], ["demo"], ["generate-data"], ["train"], ["train-rgbd"],
              ["bench", "tasks"], ["bench", "planner"], ["bench", "pomdp"], ["bench", "mrf"],
              ["bench", "skills"], ["bench", "placement"], ["bench"]]
"""Sub-commands whose ``--help`` imports none of :data:`HEAVY`."""


def run_cli(*args: str, cwd: Path = ROOT, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nesy_maniskill.jobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    for needle in needles:
        assert needle in err, err
    return err


def write_protocol(path: Path, **overrides) -> Path:
    data = {"name": "tiny", "tasks": ["simple_stack"], "robots": ["panda"], "policies": ["nesy"],
            "trials": 1, "object_set": "primitive", **overrides}
    path.write_text(yaml.safe_dump(data))
    return path


# ---------------------------------------------------------------------------- help
@pytest.mark.parametrize("args", LIGHT_HELP, ids=lambda a: " ".join(a) or "top")
def test_help_is_fast_and_plain(args):
    """``--help`` must not import ManiSkill, torch or scipy.stats (seconds each)."""
    code = (f"import sys\nfrom nesy_maniskill.jobs.cli import main\ntry:\n    main({[*args, '--help']!r})\n"
            "except SystemExit as e:\n    assert e.code in (0, None), e.code\n"
            f"print('HEAVY', [m for m in {HEAVY!r} if m in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("HEAVY []"), out.stdout[-500:]
    assert "``" not in out.stdout and ":mod:" not in out.stdout
    assert "usage: nesy-maniskill" in out.stdout


def test_bench_help_lists_the_benchmarks(capsys):
    assert main(["bench", "--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in BENCHMARKS), out
    with pytest.raises(SystemExit) as e:
        main(["bench"])
    assert e.value.code == 2
    assert "name a benchmark; valid choices" in capsys.readouterr().err


def test_plain_strips_rst_markup():
    assert plain("``nesy-maniskill eval`` runs :func:`~nesy_maniskill.eval.evaluate.evaluate` "
                 "via :mod:`nesy_maniskill.eval`") == (
        "nesy-maniskill eval runs evaluate via nesy_maniskill.eval")
    assert set(COMMANDS) >= {"eval", "report", "demo"}


# ---------------------------------------------------------------------------- eval
def test_misspelt_policy_setting_is_refused_at_load(tmp_path, capsys):
    protocol = write_protocol(tmp_path / "p.yaml", policies=[{"name": "nesy", "settings": {"tau_plann": 0.8}}])
    out = tmp_path / "run"
    assert main(["eval", "--protocol", str(protocol), "--out", str(out)]) == 2
    one_line_error(capsys, "unknown setting 'tau_plann' for policy 'nesy'; valid: tau_plan, info_gathering")
    assert not out.exists()


def test_misspelt_translator_setting_is_refused_at_load(tmp_path, capsys):
    protocol = write_protocol(tmp_path / "p.yaml", translator={"name": "noisy", "settings": {"logit_stdd": 2}})
    assert main(["eval", "--protocol", str(protocol), "--out", str(tmp_path / "run")]) == 2
    one_line_error(capsys, "unknown setting 'logit_stdd' for translator 'noisy'; valid:", "logit_std")
    assert not (tmp_path / "run").exists()


def test_negative_workers_leave_nothing_behind(tmp_path, capsys):
    protocol = write_protocol(tmp_path / "p.yaml")
    assert main(["eval", "--protocol", str(protocol), "--out", str(tmp_path / "run"), "--workers", "-1"]) == 2
    one_line_error(capsys, "--workers must be an integer >= 0", "-1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]


def test_out_naming_a_file_is_refused(tmp_path, capsys):
    protocol = write_protocol(tmp_path / "p.yaml")
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["eval", "--protocol", str(protocol), "--out", str(tmp_path / "notes.txt")]) == 2
    one_line_error(capsys, "notes.txt is a file")
    assert (tmp_path / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("below", ["file", "proc"])
def test_out_where_no_folder_can_be_made_is_refused(below, tmp_path, capsys):
    """Below a regular file (NotADirectoryError) or in /proc: one line, exit 2, no traceback."""
    protocol = write_protocol(tmp_path / "p.yaml")
    (tmp_path / "notes.txt").write_text("mine")
    out = tmp_path / "notes.txt" / "run" if below == "file" else Path("/proc") / "nesy-maniskill-run"
    assert main(["eval", "--protocol", str(protocol), "--out", str(out)]) == 2
    one_line_error(capsys, f"cannot make run folder {out}", "choose another --out")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_ctrl_c_in_any_command_exits_130(monkeypatch, capsys):
    from nesy_maniskill.jobs import report

    def interrupted(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "main", interrupted)
    assert main(["report", "runs/x"]) == 130
    assert capsys.readouterr().err.strip() == "interrupted"


def test_text_file_as_checkpoint_names_the_file(tmp_path, capsys):
    (tmp_path / "ckpt.txt").write_text("hello, not a checkpoint\n")
    protocol = write_protocol(tmp_path / "p.yaml", translator={"name": "learned", "settings": {"checkpoint": str(tmp_path / "ckpt.txt")}})
    assert main(["eval", "--protocol", str(protocol), "--out", str(tmp_path / "run")]) == 2
    one_line_error(capsys, "ckpt.txt is not a readable torch checkpoint")
    assert not (tmp_path / "run").exists()


def test_ctrl_c_says_what_is_stored_and_how_to_resume(tmp_path, capsys, monkeypatch):
    """Ctrl-C during the 4th episode: three stored, one line, exit status 130 (as shells
    report SIGINT, not 2 like a usage error); the same command then resumes."""
    monkeypatch.syspath_prepend(str(ROOT / "tests" / "eval"))
    import episode_fns

    from nesy_maniskill.jobs import eval as ev

    real = ev.evaluate
    monkeypatch.setattr(ev, "evaluate", lambda *a, **k: real(*a, **{**k, "episode_fn": episode_fns.interrupt_on_call(4)}))
    protocol = write_protocol(tmp_path / "p.yaml", trials=3, policies=["nesy", "symbolic-threshold"])
    args = ["eval", "--protocol", str(protocol), "--out", str(tmp_path / "run"), "--workers", "0", "--no-progress"]
    assert main(args) == 130
    one_line_error(capsys, "interrupted: 3 of 6 episodes are stored in", "run the same command again to resume")
    monkeypatch.setattr(ev, "evaluate", lambda *a, **k: real(*a, **{**k, "episode_fn": episode_fns.scripted}))
    assert main(args) == 0
    assert "3 episodes run, 3 already stored" in capsys.readouterr().out


# ---------------------------------------------------------------------------- report, demo
def test_report_on_a_corrupted_store(tmp_path, capsys):
    (tmp_path / "results.sqlite").write_bytes(b"\x00garbage, not sqlite" * 100)
    assert main(["report", str(tmp_path)]) == 2
    one_line_error(capsys, "results.sqlite is not a readable results store")


def test_demo_with_too_many_objects(tmp_path, capsys):
    assert main(["demo", "--num-objects", "11", "--out", str(tmp_path / "d.png")]) == 2
    one_line_error(capsys, "--num-objects", "10")
    assert not (tmp_path / "d.png").exists()


# ---------------------------------------------------------------------------- generate-data, train
def test_generate_data_bad_option_leaves_nothing_behind(tmp_path, capsys):
    assert main(["generate-data", "--out", str(tmp_path / "data"), "--scenes", "0", "--no-progress"]) == 2
    one_line_error(capsys, "generate-data: scenes must be an integer >= 1, got 0")
    assert not (tmp_path / "data").exists()


def test_train_bad_threads_and_missing_dataset(tmp_path, capsys):
    out = tmp_path / "ckpt.pt"
    assert main(["train", "--data", str(tmp_path), "--out", str(out), "--threads", "-1"]) == 2
    one_line_error(capsys, "train: --threads must be >= 0, got -1")
    assert main(["train", "--data", str(tmp_path), "--out", str(out), "--no-progress"]) == 2
    one_line_error(capsys, "train: ", "no manifest.json")
    assert not out.exists()


def test_effective_settings_are_stored(tmp_path):
    """``protocol.yaml`` lists what each policy runs with, not what its config file says."""
    from nesy_maniskill.eval.protocol import Protocol

    smoke = Protocol.load(ROOT / "eval" / "smoke.yaml")
    settings = {p.label: dict(p.settings) for p in smoke.policies}
    assert settings["nesy"]["info_gathering"] is True and settings["nesy"]["tau_plan"] == 0.73
    assert settings["nesy-noinfo"]["info_gathering"] is False
    assert (settings["symbolic-threshold"]["tau_plan"], settings["symbolic-threshold"]["monitor"]) == (0.5, False)
    smoke.save(tmp_path / "protocol.yaml")
    stored = yaml.safe_load((tmp_path / "protocol.yaml").read_text())
    assert {p["label"]: p["settings"]["info_gathering"] for p in stored["policies"]}["nesy-noinfo"] is False
    assert Protocol.load(tmp_path / "protocol.yaml").config_hash == smoke.config_hash
    bare = Protocol.from_dict({"name": "b", "tasks": ["simple_stack"], "robots": ["panda"], "trials": 1,
                               "policies": ["symbolic-threshold", "nesy"]})
    assert json.loads(json.dumps([dict(p.settings) for p in bare.policies])) == [
        {"tau_plan": 0.5, "info_gathering": False, "monitor": False}, {}]
