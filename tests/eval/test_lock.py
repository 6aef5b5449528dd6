"""One eval per run folder: a second one is refused while the first holds the folder."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from nesy_maniskill.eval.lock import LOCK_NAME, RunFolderLocked, holder, run_lock
from nesy_maniskill.jobs.cli import main

HOLD = (
    "import sys, time\n"
    "from nesy_maniskill.eval.lock import run_lock\n"
    "with run_lock(sys.argv[1]):\n"
    "    print('held', flush=True)\n"
    "    time.sleep(120)\n"
)


def test_a_second_eval_is_refused_while_the_first_holds_the_folder(tmp_path, capsys):
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline().strip() == "held"
        protocol = tmp_path / "p.yaml"
        protocol.write_text(yaml.safe_dump({"name": "t", "tasks": ["simple_stack"], "robots": ["panda"],
                                            "policies": ["nesy"], "trials": 1, "object_set": "primitive"}))
        assert main(["eval", "--protocol", str(protocol), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert f"run folder {out} is in use by another eval (pid {first.pid}" in err
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written by the refused run
    finally:
        first.kill()
        first.wait()


def test_stale_lock_is_taken_over_and_released(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(f"{dead.pid}\n")
    with run_lock(tmp_path) as path:
        assert holder(path) == os.getpid()
        with pytest.raises(RunFolderLocked, match=f"pid {os.getpid()}"), run_lock(tmp_path):
            pass
    assert not (tmp_path / LOCK_NAME).exists()
    assert sorted(p.name for p in Path(tmp_path).iterdir()) == []


def test_lock_is_released_when_the_run_fails(tmp_path):
    with pytest.raises(ZeroDivisionError), run_lock(tmp_path):
        time.sleep(0)
        _ = 1 / 0
    with run_lock(tmp_path):
        pass
