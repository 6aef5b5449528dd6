"""Backends by name: the process pool built in, Ray through the entry point this project's
pyproject declares (so ``eval`` needs no import of the application layer)."""

from __future__ import annotations

import tomllib
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

from nesy_maniskill.errors import UserError
from nesy_maniskill.eval.backends import ENTRY_POINT_GROUP, ProcessPool, make_backend
from nesy_maniskill.eval.evaluate import evaluate

ROOT = Path(__file__).resolve().parents[2]


def test_the_pool_is_built_in_and_an_object_is_used_as_it_is():
    assert make_backend("pool") == ProcessPool()
    pool = ProcessPool()
    assert make_backend(pool) is pool


def test_an_unknown_backend_is_refused_in_one_line_before_anything_is_written(protocol, tmp_path):
    with pytest.raises(UserError, match=r"--backend: unknown backend 'slurm'; valid choices: \[.*'pool'"):
        evaluate(protocol, tmp_path / "run", backend="slurm")
    assert not (tmp_path / "run").exists()


def test_the_declared_ray_entry_point_registers_the_ray_backend():
    """What an installed checkout finds in its metadata (this venv may predate the entry)."""
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]
    value = declared[ENTRY_POINT_GROUP]["ray"]
    cls = EntryPoint("ray", value, ENTRY_POINT_GROUP).load()
    assert make_backend("ray") == cls()  # registered under the entry point's name
