"""Symbolic actions: arity, printing, and which objects the skills need located."""

import pytest

from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction


def test_arity_and_printing():
    a = SymbolicAction(ActionKind.PLACE, ("o0", TABLE))
    assert str(a) == "place(o0, table)" and a.pddl_str() == "(place o0 table)"
    with pytest.raises(ValueError, match="takes 2"):
        SymbolicAction(ActionKind.PLACE, ("o0",))


def test_located_args_leave_out_the_table_and_the_held_object():
    assert SymbolicAction(ActionKind.PICK, ("o1",)).located_args == ("o1",)
    assert SymbolicAction(ActionKind.PLACE, ("o0", "o1")).located_args == ("o1",)
    assert SymbolicAction(ActionKind.PLACE, ("o0", TABLE)).located_args == ()
    assert SymbolicAction(ActionKind.PUSH_OBSTACLE, ("o2", "o1")).located_args == ("o2", "o1")
    assert SymbolicAction(ActionKind.LOOK_CLOSER, ("o3",)).located_args == ("o3",)
