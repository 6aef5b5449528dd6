import json

import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import RELATIONS, Clear, On, Relation, SymbolicState
from nesy_maniskill.symbolic.calibration import (
    Calibrator,
    brier,
    ece,
    fit_calibrator,
    fit_platt,
    fit_temperature,
    logit,
    mce,
    nll,
    reliability,
)

# bins of width 0.5: [0.1, 0.3, 0.4] -> bin 0, [0.6, 0.8, 1.0] -> bin 1
P = np.array([0.1, 0.3, 0.4, 0.6, 0.8, 1.0])
Y = np.array([0, 0, 1, 1, 1, 0])


def test_metrics_by_hand():
    r = reliability(P, Y, n_bins=2)
    assert r.counts.tolist() == [3, 3]
    np.testing.assert_allclose(r.confidence, [0.8 / 3, 2.4 / 3])
    np.testing.assert_allclose(r.accuracy, [1 / 3, 2 / 3])
    np.testing.assert_allclose(r.centres, [0.25, 0.75])
    # gaps: |1/3 - 0.8/3| = 0.2/3, |2/3 - 0.8| = 0.4/3
    assert ece(P, Y, 2) == pytest.approx(0.5 * 0.2 / 3 + 0.5 * 0.4 / 3)
    assert mce(P, Y, 2) == pytest.approx(0.4 / 3)
    assert brier(P, Y) == pytest.approx((0.01 + 0.09 + 0.36 + 0.16 + 0.04 + 1.0) / 6)
    assert nll([0.8, 0.25], [1, 0]) == pytest.approx(-(np.log(0.8) + np.log(0.75)) / 2)


def test_reliability_empty_bins_and_edges():
    r = reliability([0.05, 1.0, 0.95], [0, 1, 1])  # 10 bins; 1.0 falls in the last
    assert r.counts.tolist() == [1, 0, 0, 0, 0, 0, 0, 0, 0, 2]
    assert np.isnan(r.accuracy[1]) and np.isnan(r.confidence[1])
    d = json.loads(json.dumps(r.to_dict()))
    assert d["accuracy"][1] is None and d["counts"][9] == 2 and len(d["edges"]) == 11
    assert ece([0.05, 1.0, 0.95], [0, 1, 1]) == pytest.approx((0.05 + 0.05) / 3)


def test_perfectly_calibrated_data_has_small_ece():
    rng = np.random.default_rng(0)
    p = rng.uniform(size=20000)
    y = rng.uniform(size=p.size) < p
    assert ece(p, y) < 0.02 and mce(p, y) < 0.05


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ece([0.5, 0.5], [1]), "same shape"),
        (lambda: ece([1.5], [1]), r"\[0, 1\]"),
        (lambda: ece([np.nan], [1]), "finite"),
        (lambda: ece([0.5], [2]), "0/1"),
        (lambda: ece([], []), "at least one"),
        (lambda: ece([0.5], [1], n_bins=0), "n_bins"),
        (lambda: ece([0.5], [1], n_bins=2.5), "n_bins"),
        (lambda: mce([0.5], [1], n_bins=True), "n_bins"),
        (lambda: fit_temperature([np.inf], [1]), "finite"),
        (lambda: fit_temperature([1.0], [1], bounds=(2.0, 1.0)), "bounds"),
        (lambda: Calibrator(method="isotonic"), "valid"),
        (lambda: Calibrator(method="platt", scales=(1.0,) * 4), "5 finite"),
        (lambda: Calibrator(method="platt", scales=(-1.0,) + (1.0,) * 4), "flip"),
        (
            lambda: Calibrator.from_dict(
                {"method": "temperature", "relations": {"On": {"temperature": 0}}}
            ),
            "> 0",
        ),
        (lambda: Calibrator.from_dict({"method": "platt", "relations": {"Above": {}}}), "valid"),
        (lambda: fit_calibrator([], [], method="beta"), "valid"),
    ],
)
def test_bad_inputs_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def overconfident(rng, n=4000, scale=3.0):
    """True logits z ~ N(0, 1.5), labels ~ Bernoulli(sigmoid(z)); reported logits scale * z."""
    z = rng.normal(0, 1.5, n)
    y = rng.uniform(size=n) < 1 / (1 + np.exp(-z))
    return scale * z, y


def test_temperature_scaling_fixes_overconfidence():
    z, y = overconfident(np.random.default_rng(1))
    t = fit_temperature(z, y)
    assert t == pytest.approx(3.0, rel=0.15)
    before, after = 1 / (1 + np.exp(-z)), 1 / (1 + np.exp(-z / t))
    assert nll(after, y) < nll(before, y) - 0.05
    assert ece(after, y) < 0.5 * ece(before, y)


def test_platt_recovers_slope_and_bias():
    rng = np.random.default_rng(2)
    z = rng.normal(0, 2.0, 8000)
    y = rng.uniform(size=z.size) < 1 / (1 + np.exp(-(0.5 * z - 1.0)))
    a, b = fit_platt(z, y)
    assert a == pytest.approx(0.5, abs=0.07) and b == pytest.approx(-1.0, abs=0.1)


def test_separable_data_stays_finite():
    z = np.array([-3.0, -2.0, 2.0, 3.0])
    y = np.array([0, 0, 1, 1])
    assert fit_temperature(z, y) == pytest.approx(0.05, rel=1e-3)  # the lower bound
    a, _ = fit_platt(z, y)
    assert np.isfinite(a) and a > 0


def _beliefs(rng, make_belief, n_scenes=60):
    """Scenes over (a, b) whose On head is over-confident and whose Clear head is fine."""
    objs = ("a", "b")
    beliefs, truths = [], []
    for _ in range(n_scenes):
        z = rng.normal(0, 1.5, 2)
        on = rng.uniform(size=2) < 1 / (1 + np.exp(-z))
        zc = rng.normal(0, 1.5, 2)
        clear = rng.uniform(size=2) < 1 / (1 + np.exp(-zc))
        p = {
            On("a", "b"): 1 / (1 + np.exp(-4 * z[0])),
            On("b", "a"): 1 / (1 + np.exp(-4 * z[1])),
        }
        p.update({Clear("a"): 1 / (1 + np.exp(-zc[0])), Clear("b"): 1 / (1 + np.exp(-zc[1]))})
        beliefs.append(make_belief(objs, p, default=0.1))
        atoms = [a for a, t in zip(p, [*on, *clear], strict=True) if t]
        truths.append(SymbolicState.from_atoms(objs, atoms))
    return beliefs, truths


def test_fit_calibrator_per_relation_and_round_trip(make_belief):
    beliefs, truths = _beliefs(np.random.default_rng(3), make_belief)
    cal = fit_calibrator(beliefs, truths, "temperature", relations=[Relation.ON, Relation.CLEAR])
    assert cal.temperature(Relation.ON) > 2.0  # the over-confident head is cooled
    assert 0.6 < cal.temperature(Relation.CLEAR) < 1.6
    assert cal.temperature(Relation.TOUCHING) == 1.0  # not fitted: identity
    out = cal.apply(beliefs[0])
    assert np.all(np.diag(out.probs[Relation.ON]) == 0)
    np.testing.assert_array_equal(out.probs[Relation.TOUCHING], beliefs[0].probs[Relation.TOUCHING])
    np.testing.assert_allclose(
        out.probs[Relation.ON],
        cal.calibrate(Relation.ON, beliefs[0].probs[Relation.ON]) * (1 - np.eye(2)),
    )
    again = Calibrator.from_dict(json.loads(json.dumps(cal.to_dict())))
    assert again.method == "temperature"
    np.testing.assert_allclose(again.scales, cal.scales)
    shared = fit_calibrator(
        beliefs, truths, "temperature", per_relation=False, relations=[Relation.ON, Relation.CLEAR]
    )
    k_on, k_clear = RELATIONS.index(Relation.ON), RELATIONS.index(Relation.CLEAR)
    assert shared.scales[k_on] == shared.scales[k_clear]
    platt = fit_calibrator(beliefs, truths, "platt", relations=[Relation.ON])
    again = Calibrator.from_dict(json.loads(json.dumps(platt.to_dict())))
    assert again == platt
    assert fit_calibrator(beliefs, truths, "identity").apply(beliefs[0]) is beliefs[0]


def test_calibrated_beliefs_score_better(make_belief):
    rng = np.random.default_rng(4)
    train, train_truth = _beliefs(rng, make_belief)
    test, test_truth = _beliefs(rng, make_belief)
    cal = fit_calibrator(train, train_truth, "temperature", relations=[Relation.ON])

    def on_nll(beliefs):
        p = np.array([[b[On("a", "b")], b[On("b", "a")]] for b in beliefs]).ravel()
        y = np.array([[On("a", "b") in t, On("b", "a") in t] for t in test_truth]).ravel()
        return nll(p, y)

    assert on_nll([cal.apply(b) for b in test]) < on_nll(test) - 0.05


def test_logit_clips():
    assert np.isfinite(logit(np.array([0.0, 1.0]))).all()
