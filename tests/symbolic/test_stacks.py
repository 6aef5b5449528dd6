"""Stacks: the one reading of what stands on what."""

from nesy_maniskill.symbolic.actions import TABLE
from nesy_maniskill.symbolic.atoms import Clear, On, SymbolicState
from nesy_maniskill.symbolic.stacks import Stacks


def test_a_state_reads_as_supports_and_piles():
    state = SymbolicState.from_atoms("abcd", [On("a", "b"), On("b", "c"), Clear("a"), Clear("d")])
    stacks = Stacks.of(state)
    assert stacks.below == {"a": "b", "b": "c"} and stacks.above == {"b": "a", "c": "b"}
    assert stacks.top_of("c") == "a" and stacks.top_of("b") == "a" and stacks.top_of("a") is None
    assert stacks.top_of("d") is None
    assert stacks.reaches("a", "c") and not stacks.reaches("c", "a")
    assert stacks.cycle() is None


def test_an_object_bridging_two_stands_on_the_later_one():
    stacks = Stacks.of(SymbolicState.from_atoms("abc", [On("a", "b"), On("a", "c")]))
    assert stacks.below == {"a": "c"} and stacks.above == {"c": "a"}
    assert stacks.top_of("b") is None and stacks.top_of("c") == "a"


def test_the_table_carries_any_number_and_cycles_are_found():
    stacks: Stacks[str] = Stacks()
    stacks.put("a", TABLE)
    stacks.put("b", TABLE)
    assert stacks.below == {"a": TABLE, "b": TABLE} and stacks.above == {}
    loop: Stacks[int] = Stacks()
    loop.put(2, 0)
    loop.put(0, 1)
    assert loop.reaches(2, 1)  # down from 2 lies 1: putting 1 on 2 would close a cycle
    assert not loop.reaches(1, 2)  # nothing under 1: 2 may go on it
    loop.put(1, 2)
    assert loop.cycle() == [0, 1, 2]
    assert loop.top_of(0) == 1  # the walk up stops where it would come back to its start
