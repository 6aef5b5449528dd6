import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import Clear, LeftOf, On, Relation, Touching
from nesy_maniskill.symbolic.mrf import MRFWeights, build_mrf, loopy_bp
from nesy_maniskill.symbolic.uncertainty import (
    AtomSubset,
    atom_uncertainty,
    dependency_uncertainty,
    dependency_uncertainty_from,
    state_uncertainty,
)

OBJ = ("a", "b")


def h2(p):
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def test_atom_uncertainty():
    np.testing.assert_allclose(atom_uncertainty([0.0, 0.2, 0.5, 0.9, 1.0]), [0, 0.2, 0.5, 0.1, 0])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        atom_uncertainty([1.2])


def test_state_uncertainty_by_hand(make_belief):
    # u: On(a,b) 0.2, Clear(b) 0.4, Touching(a,b) 0.1 (one fact), the rest 0
    belief = make_belief(OBJ, {On("a", "b"): 0.8, Clear("b"): 0.4, Touching("a", "b"): 0.9})
    assert state_uncertainty(belief) == pytest.approx(1 - 0.8 * 0.6 * 0.9)
    on_only = AtomSubset.of_relations(Relation.ON)
    assert state_uncertainty(belief, on_only) == pytest.approx(0.2)
    assert state_uncertainty(belief, AtomSubset.of_relations("Touching")) == pytest.approx(0.1)
    picked = AtomSubset.of_atoms([Clear("b"), Touching("b", "a"), Touching("a", "b")])
    assert state_uncertainty(belief, picked) == pytest.approx(1 - 0.6 * 0.9)
    assert state_uncertainty(belief, AtomSubset.of_atoms([])) == 0.0


def test_state_uncertainty_of_many_confident_atoms_does_not_underflow(make_belief):
    objects = tuple(f"o{i}" for i in range(12))
    belief = make_belief(objects, default=1e-9)
    u = state_uncertainty(belief)
    assert 0 < u < 1e-6


def test_symmetric_reads_that_disagree_are_one_fact(make_belief):
    belief = make_belief(OBJ)
    probs = dict(belief.probs)
    t = np.array([[0.0, 0.9], [0.1, 0.0]])  # logits +-2.2 average to 0.5
    probs[Relation.TOUCHING] = t
    u = state_uncertainty(belief.with_probs(probs), AtomSubset.of_relations(Relation.TOUCHING))
    assert u == pytest.approx(0.5)


def test_dependency_uncertainty_credits_constraints(make_belief):
    # On(a,b) and Clear(b) both coin flips, but the exclusion ties them together
    belief = make_belief(OBJ, {On("a", "b"): 0.5, Clear("b"): 0.5, Clear("a"): 0.99}, 0.01)
    pair = AtomSubset.of_atoms([On("a", "b"), Clear("b")])
    dep = dependency_uncertainty(belief, pair)
    free = dependency_uncertainty(belief, pair, weights=MRFWeights(*(0.0,) * 6))
    assert free == pytest.approx(2.0, abs=1e-3)  # two independent fair bits
    assert dep < 0.75 * free
    assert dependency_uncertainty(belief) >= dep  # the whole state includes the pair


def test_dependency_uncertainty_from_an_existing_run(make_belief):
    belief = make_belief(OBJ, {LeftOf("a", "b"): 0.6, LeftOf("b", "a"): 0.6}, 0.02)
    mrf = build_mrf(belief)
    result = loopy_bp(mrf)
    sub = AtomSubset.of_relations(Relation.LEFT_OF)
    assert dependency_uncertainty_from(mrf, result, sub) == pytest.approx(
        dependency_uncertainty(belief, sub)
    )
    assert 0 < dependency_uncertainty_from(mrf, result, sub) < 2 * h2(0.6)


def test_certain_belief_has_no_uncertainty(make_belief):
    belief = make_belief(OBJ, {On("a", "b"): 1.0, Touching("a", "b"): 1.0, Clear("a"): 1.0})
    assert state_uncertainty(belief) == 0.0
    assert dependency_uncertainty(belief) < 1e-3


def test_bad_subsets_raise(make_belief):
    belief = make_belief(OBJ)
    with pytest.raises(ValueError, match="not both"):
        AtomSubset(relations=(Relation.ON,), atoms=(On("a", "b"),))
    with pytest.raises(ValueError, match="unknown relation"):
        AtomSubset.of_relations("Above")
    with pytest.raises(TypeError, match="GroundAtom"):
        AtomSubset.of_atoms(["On(a, b)"])
    with pytest.raises(KeyError, match="unknown object"):
        state_uncertainty(belief, AtomSubset.of_atoms([On("a", "z")]))
