"""Backend options, the runtime env, and the one-line answer when Ray is missing."""

import sys
from pathlib import Path

import pytest
from episode_fns import make_protocol

from nesy_maniskill.jobs.cli import main as cli_main
from nesy_maniskill.jobs.ray.cluster import (
    INSTALL_HINT,
    PROJECT_ROOT,
    RayOptions,
    RayOptionsError,
    runtime_env,
)


def eval_main(args):
    return cli_main(["eval", *args])


def test_without_ray_backend_ray_is_one_line_naming_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    make_protocol().save(tmp_path / "p.yaml")
    out = tmp_path / "run"
    code = eval_main(["--protocol", str(tmp_path / "p.yaml"), "--out", str(out), "--backend", "ray"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and INSTALL_HINT in err
    assert not out.exists()  # nothing left behind
    code = cli_main(["generate-data", "--out", str(tmp_path / "data"), "--backend", "ray", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and INSTALL_HINT in err
    assert not (tmp_path / "data").exists()


def test_backend_flags_are_checked(tmp_path, capsys):
    make_protocol().save(tmp_path / "p.yaml")
    base = ["--protocol", str(tmp_path / "p.yaml"), "--out", str(tmp_path / "run")]
    assert eval_main([*base, "--backend", "ray", "--actors", "0"]) == 2
    assert "--actors must be an integer >= 1, got 0" in capsys.readouterr().err
    assert eval_main([*base, "--address", "auto"]) == 2
    assert "--address needs --backend ray" in capsys.readouterr().err
    with pytest.raises(RayOptionsError, match="recycle-every"):
        RayOptions(recycle_every=0)
    assert not (tmp_path / "run").exists()


def test_runtime_env_is_cheap_locally_and_ships_the_project_to_a_cluster(monkeypatch):
    monkeypatch.setenv("MS_ASSET_DIR", "/data/maniskill")
    monkeypatch.setenv("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    local = runtime_env(None)
    assert set(local) == {"env_vars"}  # no packaging, the workers share this venv
    paths = local["env_vars"]["PYTHONPATH"].split(":")
    assert str(Path(__file__).resolve().parents[2] / "eval") in paths  # this process's test folder
    assert not any(p.startswith(sys.prefix) for p in paths)  # not the venv's own paths
    cluster = runtime_env("auto")
    assert cluster["env_vars"] == {"MS_ASSET_DIR": "/data/maniskill", "MS_SKIP_ASSET_DOWNLOAD_PROMPT": "1"}
    assert cluster["working_dir"] == str(PROJECT_ROOT) and (PROJECT_ROOT / "pyproject.toml").is_file()
    assert {".venv", "runs", ".git"} <= set(cluster["excludes"])
