import json

import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import (
    Clear,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
    Touching,
)
from nesy_maniskill.symbolic.thresholds import (
    DEFAULT_GRID,
    OnGeometry,
    Thresholds,
    best_threshold,
    fit_thresholds,
    on_violation,
    precision_recall_f1,
    relation_scores,
    scores_at,
    validate_on,
)


def test_default_grid():
    assert DEFAULT_GRID[0] == 0.1 and DEFAULT_GRID[-1] == 0.9 and len(DEFAULT_GRID) == 17


def test_precision_recall_f1_vectorised_and_empty_cases():
    labels = np.array([1, 1, 0, 0, 1], dtype=bool)
    preds = np.array([[1, 0, 1, 0, 1], [0, 0, 0, 0, 0], [1, 1, 1, 1, 1]], dtype=bool)
    p, r, f = precision_recall_f1(preds, labels)
    np.testing.assert_allclose(p, [2 / 3, 1.0, 3 / 5])
    np.testing.assert_allclose(r, [2 / 3, 0.0, 1.0])
    np.testing.assert_allclose(f, [2 / 3, 0.0, 0.75])
    # nothing to find and nothing claimed is perfect; a false claim is not
    assert precision_recall_f1(np.zeros(3, bool), np.zeros(3, bool))[2] == 1.0
    p, r, f = precision_recall_f1(np.array([1, 0, 0], bool), np.zeros(3, bool))
    assert (p, r, f) == (0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="broadcast"):
        precision_recall_f1(np.zeros(3, bool), np.zeros(4, bool))


def test_best_threshold_picks_the_f1_maximiser():
    # positives at 0.32..0.38, negatives at 0.05..0.29 and one at 0.36
    probs = np.array([0.32, 0.35, 0.38, 0.05, 0.12, 0.29, 0.36])
    labels = np.array([1, 1, 1, 0, 0, 0, 0])
    t, f1 = best_threshold(probs, labels)
    # t=0.30 gives F1 6/7 (one FP), t=0.35 only 0.4; brute force agrees
    brute = {g: precision_recall_f1(probs > g, labels.astype(bool))[2] for g in DEFAULT_GRID}
    assert t == 0.3 and f1 == pytest.approx(max(brute.values())) == pytest.approx(6 / 7)


def test_ties_go_toward_one_half():
    probs = np.array([0.95, 0.05])  # every grid value in (0.05, 0.95) is perfect
    labels = np.array([1, 0])
    assert best_threshold(probs, labels) == (0.5, 1.0)
    assert best_threshold(probs, labels, grid=[0.2, 0.4, 0.6])[0] == 0.6  # 0.4/0.6 tie -> higher
    assert best_threshold(probs, labels, grid=[0.1, 0.3])[0] == 0.3


def test_fit_thresholds_per_relation(make_belief):
    rng = np.random.default_rng(0)
    objs = ("a", "b", "c")
    beliefs, truths = [], []
    for _ in range(30):
        truth_on = rng.random() < 0.5
        atoms = [On("a", "b")] if truth_on else []
        # a timid On head: true atoms score ~0.3, false ones ~0.1; Clear is sharp
        belief = make_belief(
            objs,
            {
                On("a", "b"): rng.uniform(0.26, 0.34) if truth_on else rng.uniform(0.02, 0.18),
                Clear("a"): 0.9,
                Clear("b"): 0.2 if truth_on else 0.9,
                Clear("c"): 0.9,
            },
            default=0.05,
        )
        atoms += [Clear("a"), Clear("c")] + ([] if truth_on else [Clear("b")])
        beliefs.append(belief)
        truths.append(SymbolicState.from_atoms(objs, atoms))
    th = fit_thresholds(beliefs, truths)
    assert 0.18 <= th[Relation.ON] <= 0.26
    assert th[Relation.CLEAR] == 0.5
    scores = relation_scores(beliefs, truths, th)
    assert scores[Relation.ON].f1 == 1.0
    assert relation_scores(beliefs, truths, 0.5)[Relation.ON].recall == 0.0
    only_on = fit_thresholds(beliefs, truths, relations=[Relation.ON])
    assert only_on[Relation.ON] == th[Relation.ON] and only_on[Relation.CLEAR] == 0.5


def test_scores_at_counts():
    s = scores_at([0.9, 0.6, 0.4, 0.1], [1, 0, 1, 0], 0.5)
    assert (s.tp, s.fp, s.fn, s.tn) == (1, 1, 1, 1)
    assert s.precision == s.recall == s.f1 == 0.5


def test_thresholds_mapping_and_serialisation(make_belief):
    th = Thresholds(on=0.6, touching=0.3)
    assert th[Relation.ON] == 0.6 and th["Touching"] == 0.3 and th[Relation.CLEAR] == 0.5
    assert dict(th) == {r: th[r] for r in Relation} and len(th) == 5
    assert Thresholds.from_dict(json.loads(json.dumps(th.to_dict()))) == th
    assert Thresholds.from_dict({"on": 0.7}).on == 0.7
    belief = make_belief(("a", "b"), {On("a", "b"): 0.55, Touching("a", "b"): 0.35})
    state = belief.threshold(th)
    assert On("a", "b") not in state and Touching("a", "b") in state
    assert hash(th) == hash(Thresholds(on=0.6, touching=0.3))


@pytest.mark.parametrize(
    "make, exc, match",
    [
        (lambda: Thresholds(on=1.0), ValueError, "on=1.0"),
        (lambda: Thresholds(clear=float("nan")), ValueError, "clear"),
        (lambda: Thresholds.from_dict({"Above": 0.5}), ValueError, "valid"),
        (lambda: Thresholds.from_dict([0.5]), TypeError, "mapping"),
        (lambda: best_threshold([0.5], [1], grid=[]), ValueError, "non-empty"),
        (lambda: best_threshold([0.5], [1], grid=[0.0, 0.5]), ValueError, r"\(0, 1\)"),
        (lambda: best_threshold([1.5], [1]), ValueError, r"\[0, 1\]"),
        (lambda: best_threshold([0.5, 0.2], [1]), ValueError, "length"),
        (lambda: best_threshold([0.5], [2]), ValueError, "0/1"),
        (lambda: OnGeometry(decay=0.0), ValueError, "decay"),
        (lambda: on_violation(np.zeros((3, 2))), ValueError, r"\(N, 3\)"),
    ],
)
def test_bad_inputs_raise(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def _est(name, x, y, z):
    return ObjectEstimate(name, (x, y, z), (0.04, 0.04, 0.04))


def test_validate_on_scales_by_violation(make_belief):
    objs = ("a", "b", "c", "d")
    estimates = {
        "a": _est("a", 0.0, 0.0, 0.06),  # on b: 4 cm above, same xy
        "b": _est("b", 0.0, 0.0, 0.02),
        "c": _est("c", 0.05, 0.0, 0.02),  # beside b, same height
    }  # d has no estimate
    probs = {On(x, y): 0.8 for x in objs for y in objs if x != y}
    belief = make_belief(objs, probs, estimates=estimates)
    out = validate_on(belief)
    assert out[On("a", "b")] == pytest.approx(0.8)
    assert out[On("c", "b")] == pytest.approx(0.8 * np.exp(-2.0))  # 2 cm short of the gap
    assert out[On("b", "a")] == pytest.approx(0.8 * np.exp(-6.0))  # 4 cm below: 6 cm short
    assert out[On("a", "d")] == 0.8 and out[On("d", "a")] == 0.8
    far = make_belief(
        ("a", "b"),
        {On("a", "b"): 0.8},
        estimates={"a": _est("a", 0.2, 0.0, 0.06), "b": _est("b", 0.0, 0.0, 0.02)},
    )
    assert validate_on(far)[On("a", "b")] == pytest.approx(0.8 * np.exp(-5.0))  # 5 cm too far
    for rel in Relation:
        if rel is not Relation.ON:
            np.testing.assert_array_equal(out.probs[rel], belief.probs[rel])
    plain = ProbabilisticSymbolicState(belief.objects, belief.probs)
    assert validate_on(plain) is plain
