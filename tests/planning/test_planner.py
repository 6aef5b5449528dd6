"""Plan simulation: expected effects, applicability and whole-plan simulation."""

from __future__ import annotations

import random

import pytest

from nesy_maniskill.planning import applicable, apply, expected_effects, plan, simulate
from nesy_maniskill.planning.random_problems import random_problem
from nesy_maniskill.symbolic import (
    TABLE,
    ActionKind,
    Clear,
    CloseTo,
    LeftOf,
    On,
    Relation,
    SymbolicAction,
    SymbolicState,
    Touching,
)

OBJECTS = ("a", "b", "c", "d")
# a on b on table; c and d on the table; c close to and touching d
STATE = SymbolicState.from_atoms(OBJECTS, [
    On("a", "b"), Clear("a"), Clear("c"), Clear("d"), LeftOf("c", "d"),
    CloseTo("c", "d"), CloseTo("d", "c"), Touching("c", "d"), Touching("d", "c"),
])


HOLD_A = SymbolicState(OBJECTS, STATE.atoms - {On("a", "b")} | {Clear("b")})
HOLD_A_C_ON_B = SymbolicState(OBJECTS, HOLD_A.atoms - {Clear("b"), Clear("c")} | {On("c", "b")})


def act(kind: str, *args: str) -> SymbolicAction:
    return SymbolicAction(ActionKind(kind), args)


@pytest.mark.parametrize(
    ("action", "holding", "add", "delete"),
    [
        (act("pick", "a"), None, {Clear("b")}, {On("a", "b")}),
        (act("pick", "c"), None, set(), set()),  # from the table: no atom changes, c is held
        (act("place", "a", "c"), "a", {On("a", "c")}, {Clear("c")}),
        (act("place", "a", TABLE), "a", set(), set()),
        (act("look_closer", "d"), None, set(), set()),
        (act("push_obstacle", "c", "d"), None, set(),
         {CloseTo("c", "d"), CloseTo("d", "c"), Touching("c", "d"), Touching("d", "c")}),
    ],
)
def test_expected_effects(action, holding, add, delete):
    state = HOLD_A if holding == "a" else STATE
    assert applicable(action, state, holding)
    assert expected_effects(action, state, holding) == (frozenset(add), frozenset(delete))


def test_apply_predicts_the_next_state_and_the_gripper():
    after, held = apply(act("pick", "a"), STATE)
    assert held == "a"
    assert On("a", "b") not in after and Clear("b") in after
    assert Clear("a") in after  # nothing stands on a held block (the project's definition)
    assert LeftOf("c", "d") in after  # scene relations pick does not predict carry over
    after, held = apply(act("place", "a", "d"), after, held)
    assert held is None and On("a", "d") in after and Clear("d") not in after


@pytest.mark.parametrize(
    ("state", "holding", "action", "why"),
    [
        (STATE, None, act("pick", "b"), "clear"),  # a stands on b
        (HOLD_A, "a", act("pick", "c"), "handempty"),
        (HOLD_A, "a", act("pick", "a"), "stands on nothing"),  # already held
        (STATE, None, act("place", "c", "d"), "holding"),
        (HOLD_A_C_ON_B, "a", act("place", "a", "b"), "clear"),  # c stands on b
        (HOLD_A, "a", act("look_closer", "d"), "handempty"),
        (STATE, None, act("push_obstacle", "a", "d"), "closeto"),  # a is not near d
        (HOLD_A, "a", act("place", "a", "zz"), "unknown object"),
        (STATE, None, act("pick", "zz"), "unknown object"),
    ],
)
def test_inapplicable_actions_are_refused(state, holding, action, why):
    assert not applicable(action, state, holding)
    with pytest.raises(ValueError, match=why):
        apply(action, state, holding)


def test_simulated_plans_reach_their_goals():
    rng = random.Random(21)
    for _ in range(60):
        p = random_problem(rng, rng.randint(3, 8), goal_size=(1, 3), clear_prob=0.5,
                           table_prob=0.2, hold_prob=0.3)
        result = plan(p.state, p.goal, p.holding)
        states = simulate(result.plan, p.state, p.holding)
        assert len(states) == len(result.plan)
        final, held = states[-1]
        for atom in p.goal:
            assert held not in atom.args
            if atom.args[-1] == TABLE:
                assert not any(a.args[0] == atom.args[0] for a in final.of(Relation.ON))
            else:
                assert atom in final, (atom, result.plan)
