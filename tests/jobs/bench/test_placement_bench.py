"""The placement benchmark on one short episode: it measures the commanded resting poses' errors."""

import json

import pytest

from nesy_maniskill.jobs.bench.placement import Errors, main


def test_errors_are_rms_and_p95_per_axis_yaw_over_boxes_only():
    e = Errors.of([(0.003, 0.0, -0.004, None), (-0.004, 0.0, 0.003, 2.0)])
    assert e.count == 2
    assert e.rms[0] == pytest.approx(((0.003**2 + 0.004**2) / 2) ** 0.5) and e.rms[1] == 0.0
    assert e.rms[3] == pytest.approx(2.0) and e.p95[3] == pytest.approx(2.0)
    assert Errors.of([]).count == 0


@pytest.mark.slow
def test_benchmark_writes_the_errors_as_json(tmp_path, capsys):
    path = tmp_path / "placement.json"
    assert main(["--seeds", "1", "--robots", "panda", "--tasks", "simple_stack", "--object-set", "primitive",
                 "--json", str(path)]) == 0
    assert "place" in capsys.readouterr().out
    out = json.loads(path.read_text())
    assert out["place"]["count"] >= 1 and out["robots"] == ["panda"]
    assert all(0.0 <= v < 0.01 for v in out["place"]["rms"][:3])  # placed within a centimetre
    with pytest.raises(SystemExit):
        main(["--robots", "kuka"])
