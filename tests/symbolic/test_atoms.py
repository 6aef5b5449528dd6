import numpy as np
import pytest

from nesy_maniskill.symbolic import (
    Clear,
    GroundAtom,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
    Touching,
    all_ground_atoms,
)


def test_atom_str_parse_and_pddl_round_trip():
    atom = On("o0", "o1")
    assert str(atom) == "On(o0, o1)"
    assert GroundAtom.parse(str(atom)) == atom
    assert atom.pddl_str() == "(on o0 o1)"
    assert Clear("o2").pddl_str() == "(clear o2)"


def test_atoms_reject_wrong_arity_and_self_relations():
    with pytest.raises(ValueError, match="takes 1"):
        GroundAtom(Relation.CLEAR, ("a", "b"))
    with pytest.raises(ValueError, match="distinct"):
        On("a", "a")
    with pytest.raises(ValueError, match="valid"):
        GroundAtom.parse("Above(a, b)")


def test_state_membership_and_unknown_objects():
    s = SymbolicState.from_atoms(["a", "b"], [On("a", "b"), Clear("a")])
    assert On("a", "b") in s and On("b", "a") not in s
    assert s.holds([On("a", "b"), Clear("a")])
    with pytest.raises(ValueError, match="not in"):
        SymbolicState.from_atoms(["a"], [On("a", "z")])


def test_all_ground_atoms_counts():
    atoms = list(all_ground_atoms(["a", "b", "c"]))
    # 4 binary relations x 6 ordered pairs + 3 Clear atoms
    assert len(atoms) == 4 * 6 + 3
    assert len(set(atoms)) == len(atoms)


def test_probabilistic_state_queries():
    s = SymbolicState.from_atoms(["a", "b", "c"], [On("a", "b"), Touching("a", "b")])
    b = ProbabilisticSymbolicState.from_state(s, p_true=0.9, p_false=0.1)
    assert b.prob(On("a", "b")) == pytest.approx(0.9)
    assert b[On("b", "a")] == pytest.approx(0.1)
    assert b.uncertain(0.7) == []
    probs = dict(b.probs)
    probs[Relation.CLEAR] = np.array([0.5, 0.65, 0.95])
    b2 = b.with_probs(probs)
    assert b2.uncertain(0.7) == [Clear("a"), Clear("b")]
    assert Clear("c") in b2.certain_true(0.7)
    assert b2.threshold(0.5) == SymbolicState.from_atoms(
        ["a", "b", "c"], [On("a", "b"), Touching("a", "b"), Clear("b"), Clear("c")]
    )
    with pytest.raises(ValueError, match="tau"):
        b.uncertain(0.3)


def test_probabilistic_state_validates_shapes_and_range():
    s = SymbolicState.from_atoms(["a", "b"], [])
    b = ProbabilisticSymbolicState.from_state(s)
    bad = dict(b.probs)
    bad[Relation.ON] = np.zeros((3, 3))
    with pytest.raises(ValueError, match="shape"):
        ProbabilisticSymbolicState(b.objects, bad)
    bad[Relation.ON] = np.full((2, 2), 1.5)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        ProbabilisticSymbolicState(b.objects, bad)
    with pytest.raises(KeyError, match="unknown object"):
        b.prob(On("a", "zz"))


def test_an_estimate_carries_a_frozen_covariance_with_its_95_percent_region():
    from nesy_maniskill.symbolic.atoms import CHI2_95_3D, ObjectEstimate, diagonal_covariance

    unknown = ObjectEstimate("o", (0.0, 0.0, 0.0), (0.05,) * 3)
    assert unknown.covariance is None and unknown.position_std is None and unknown.within_95((0, 0, 0)) is None
    cov = np.diag([0.01**2, 0.02**2, 0.005**2, 0.1**2])
    est = ObjectEstimate("o", (0.1, 0.2, 0.03), (0.05,) * 3, covariance=cov)
    assert isinstance(est.covariance, tuple) and hash(est) == hash(ObjectEstimate("o", (0.1, 0.2, 0.03), (0.05,) * 3, covariance=cov))
    assert est.position_std == pytest.approx((0.01, 0.02, 0.005))
    np.testing.assert_allclose(est.covariance_matrix, cov)
    assert est.covariance == diagonal_covariance(0.01, 0.02, 0.005, 0.1)
    rng = np.random.default_rng(0)
    draws = rng.multivariate_normal(est.position, cov[:3, :3], 4000)
    assert np.mean([est.within_95(p) for p in draws]) == pytest.approx(0.95, abs=0.015)
    assert est.position_mahalanobis2((0.1 + 0.02, 0.2, 0.03)) == pytest.approx(4.0) and 4.0 < CHI2_95_3D
    exact = ObjectEstimate("o", (0.1, 0.2, 0.03), (0.05,) * 3, covariance=np.zeros((4, 4)))
    assert exact.within_95((0.1, 0.2, 0.03)) and not exact.within_95((0.1, 0.2, 0.031))


@pytest.mark.parametrize("cov, message", [(np.eye(3), "4x4"), (np.full((4, 4), np.nan), "finite"),
                                          (-np.eye(4), ">= 0")])
def test_malformed_covariances_are_refused(cov, message):
    from nesy_maniskill.symbolic.atoms import ObjectEstimate

    with pytest.raises(ValueError, match=message):
        ObjectEstimate("o", (0.0, 0.0, 0.0), (0.05,) * 3, covariance=cov)
