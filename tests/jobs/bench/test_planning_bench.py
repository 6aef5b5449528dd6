"""The planning benchmark's command line and JSON layout (timings are not asserted)."""

from __future__ import annotations

import json

import pytest

from nesy_maniskill.jobs.bench import planner as bench


def test_bench_prints_a_table_and_writes_the_json_layout(tmp_path, capsys):
    out = tmp_path / "sub" / "planning.json"
    assert bench.main(["--problems", "4", "--seed", "3", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["objects"] for r in rows] == list(bench.SIZES)
    for r in rows:
        assert set(r) == {"objects", "problems", "median_ms", "p95_ms", "mean_plan_length"}
        assert r["problems"] == 4
        assert 0 < r["median_ms"] <= r["p95_ms"]
        assert r["mean_plan_length"] >= 1  # generated goals never hold initially
    table = capsys.readouterr().out
    assert "median ms" in table and len(table.strip().splitlines()) == 1 + len(bench.SIZES)


def test_bench_is_reproducible_in_plan_lengths():
    a = bench.run(5, seed=1, sizes=(5,))
    b = bench.run(5, seed=1, sizes=(5,))
    assert a[0]["mean_plan_length"] == b[0]["mean_plan_length"]


def test_bench_rejects_bad_problem_counts():
    with pytest.raises(SystemExit):
        bench.main(["--problems", "0"])
