"""The geometry scores of ``bench perception``: conventions a translator cannot game."""

from __future__ import annotations

import numpy as np
import pytest

from nesy_maniskill.perception.estimate_scores import geometry_summary, score_estimate
from nesy_maniskill.symbolic.atoms import ObjectEstimate, diagonal_covariance

TRUE = dict(centre=(0.1, 0.0, 0.05), yaw=0.3, size=(0.12, 0.06, 0.1), shape="box", visibility=1.0)


def _score(est, named_right=True, **truth):
    t = {**TRUE, **truth}
    return score_estimate(est, t["centre"], t["yaw"], t["size"], t["shape"], t["visibility"], named_right)


def test_a_box_is_scored_modulo_its_symmetry_and_its_sides_naming():
    """Turned by half a turn, or by a quarter with its sides named the other way round,
    it is the same box: no yaw or size error."""
    for yaw, size in [(0.3 + np.pi, (0.12, 0.06, 0.1)), (0.3 - np.pi / 2, (0.06, 0.12, 0.1))]:
        s = _score(ObjectEstimate("o", TRUE["centre"], size, yaw))
        assert s.yaw_error_deg == pytest.approx(0.0, abs=1e-9) and s.size_error == pytest.approx(0.0)
    assert _score(ObjectEstimate("o", TRUE["centre"], TRUE["size"], 0.3 + np.radians(5))).yaw_error_deg == pytest.approx(5.0)
    square = _score(ObjectEstimate("o", TRUE["centre"], (0.06, 0.06, 0.1), 0.3 + np.pi / 2), size=(0.06, 0.06, 0.1))
    assert square.yaw_error_deg == pytest.approx(0.0, abs=1e-9)  # a square footprint: modulo a quarter turn


def test_cylinders_have_no_yaw_error_and_wrong_names_no_size_error():
    est = ObjectEstimate("o", (0.1, 0.003, 0.05), (0.07, 0.07, 0.1), 1.0)
    s = _score(est, named_right=False, shape="cylinder")
    assert s.yaw_error_deg is None and s.size_error is None and s.inside_95 is None
    assert s.position_error == pytest.approx(0.003)


def test_the_summary_counts_coverage_over_the_estimates_with_a_covariance():
    rng = np.random.default_rng(0)
    cov = diagonal_covariance(0.004, 0.004, 0.002, 0.05)
    scores = []
    for _ in range(2000):
        pos = np.asarray(TRUE["centre"]) + rng.normal(0.0, [0.004, 0.004, 0.002])
        scores.append(_score(ObjectEstimate("o", tuple(pos), TRUE["size"], 0.3, covariance=cov), visibility=rng.uniform()))
    scores.append(_score(ObjectEstimate("o", (0.2, 0.0, 0.05), TRUE["size"], 0.3)))  # no covariance
    g = geometry_summary(scores)
    assert g["coverage_95"] == pytest.approx(0.95, abs=0.015) and g["n_with_covariance"] == 2000
    assert g["position_error_m"]["n"] == 2001 and g["position_error_m"]["max"] == pytest.approx(0.1)
    assert 0 < g["visible_position_error_m"]["n"] < 2001 and 0.9 < g["position_error_m"]["within_1cm"] < 1.0
    assert geometry_summary([])["coverage_95"] is None
