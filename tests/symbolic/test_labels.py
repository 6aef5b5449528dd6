import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import Clear, On, Relation, SymbolicState
from nesy_maniskill.symbolic.labels import atom_entries, paired_arrays, truth_arrays


def test_truth_arrays_and_atom_entries():
    state = SymbolicState.from_atoms(("a", "b", "c"), [On("a", "b"), Clear("a"), Clear("c")])
    t = truth_arrays(state)
    assert t[Relation.CLEAR].tolist() == [True, False, True]
    assert t[Relation.ON][0, 1] and t[Relation.ON].sum() == 1
    # off-diagonal, row-major: (a,b) (a,c) (b,a) (b,c) (c,a) (c,b)
    assert atom_entries(t[Relation.ON]).tolist() == [True, False, False, False, False, False]
    with pytest.raises(ValueError, match="shape"):
        atom_entries(np.zeros((2, 3)))


def test_paired_arrays_concatenates_and_checks(make_belief):
    objs = ("a", "b")
    belief = make_belief(objs, {On("a", "b"): 0.7}, 0.1)
    truth = SymbolicState.from_atoms(objs, [On("a", "b")])
    data = paired_arrays([belief, belief], [truth, truth], [Relation.ON])
    p, y = data[Relation.ON]
    assert p.tolist() == [0.7, 0.1, 0.7, 0.1] and y.tolist() == [True, False, True, False]
    with pytest.raises(ValueError, match="1 true states"):
        paired_arrays([belief, belief], [truth])
    with pytest.raises(ValueError, match="differ"):
        paired_arrays([belief], [SymbolicState.from_atoms(("b", "a"), [])])
