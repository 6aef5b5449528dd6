"""Ground truth on hand-built scenes, as pure functions of boxes and contacts."""

import numpy as np

from nesy_maniskill.symbolic import Clear, CloseTo, LeftOf, On, Touching
from nesy_maniskill.symbolic.predicates import ground_truth_state


def boxes(centres, half=0.02):
    c = np.asarray(centres, dtype=float)
    return c - half, c + half


def test_stack_of_three_gives_exactly_the_stack_atoms():
    lo, hi = boxes([[0, 0, 0.02], [0, 0, 0.06], [0, 0, 0.10]])
    s = ground_truth_state(["a", "b", "c"], lo, hi)
    on = {x for x in s if x.relation.value == "On"}
    assert on == {On("b", "a"), On("c", "b")}
    assert {x for x in s if x.relation.value == "Clear"} == {Clear("c")}
    touching = {x for x in s if x.relation.value == "Touching"}
    assert touching == {Touching("a", "b"), Touching("b", "a"), Touching("b", "c"), Touching("c", "b")}
    assert not [x for x in s if x.relation.value == "LeftOf"]  # same y: nobody is left of anybody


def test_two_side_by_side_apart():
    lo, hi = boxes([[0, 0.0, 0.02], [0, 0.10, 0.02]])
    s = ground_truth_state(["a", "b"], lo, hi)
    assert set(s) == {Clear("a"), Clear("b"), LeftOf("b", "a"), CloseTo("a", "b"), CloseTo("b", "a")}


def test_touching_side_by_side_is_not_on():
    lo, hi = boxes([[0, 0.0, 0.02], [0, 0.04, 0.02]])
    s = ground_truth_state(["a", "b"], lo, hi)
    assert Touching("a", "b") in s and Touching("b", "a") in s
    assert On("a", "b") not in s and On("b", "a") not in s
    assert LeftOf("b", "a") in s


def test_contacts_from_physics_override_geometry():
    lo, hi = boxes([[0, 0, 0.02], [0, 0, 0.06]])
    no_contact = np.zeros((2, 2), dtype=bool)
    s = ground_truth_state(["a", "b"], lo, hi, no_contact)
    assert On("b", "a") not in s and Touching("a", "b") not in s


def test_far_objects_are_not_close():
    lo, hi = boxes([[0, 0, 0.02], [0.3, 0, 0.02]])
    s = ground_truth_state(["a", "b"], lo, hi)
    assert CloseTo("a", "b") not in s
