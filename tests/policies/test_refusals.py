"""The refusal rule (policies.base.Refusals) and the NeSy family under it (no simulator)."""

import numpy as np
import pytest

from nesy_maniskill.planning import plan
from nesy_maniskill.policies import make_policy
from nesy_maniskill.policies.base import AROUND, REFUSALS, Refusals
from nesy_maniskill.skills.config import Failure
from nesy_maniskill.symbolic import (
    ActionKind,
    ActionOutcome,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicAction,
    SymbolicState,
)

OBJS = ("a", "b", "c", "d")
GOAL = (On("a", "b"), On("b", "c"))
FAMILY = ("nesy", "nesy-noinfo", "nesy-paper", "symbolic-threshold", "oracle")


def pick(x):
    return SymbolicAction(ActionKind.PICK, (x,))


def place(x, y):
    return SymbolicAction(ActionKind.PLACE, (x, y))


def look(x):
    return SymbolicAction(ActionKind.LOOK_CLOSER, (x,))


def located(atoms=(), objs=OBJS) -> ProbabilisticSymbolicState:
    """A certain belief over ``objs`` with an estimate of every object (so actions run)."""
    base = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(objs, atoms), p_true=0.97, p_false=0.03)
    est = {o: ObjectEstimate(o, (0.0, 0.1 * i, 0.03), (0.05, 0.05, 0.05)) for i, o in enumerate(objs)}
    return ProbabilisticSymbolicState(objs, base.probs, est)


def test_refusal_vocabularies_are_skill_failures():
    names = {f.value for f in Failure}
    assert REFUSALS <= names and AROUND <= names  # a renamed failure must not silently stop blocking
    assert {"planning_timeout", "unreachable", "too_wide"} <= REFUSALS


def test_a_refusal_bars_at_once_another_failure_the_second_time_in_a_row():
    r = Refusals().after(ActionOutcome(pick("c"), False, failure="too_wide"))
    assert r.actions == {pick("c")} and r.why() == ["pick(c) (too_wide)"]
    missed = Refusals().after(ActionOutcome(pick("c"), False, failure="grasp_missed"))
    assert missed.actions == frozenset()  # a miss may not recur: one more try
    assert missed.after(ActionOutcome(pick("c"), False, failure="grasp_missed")).actions == {pick("c")}
    other = missed.after(ActionOutcome(pick("d"), False, failure="grasp_missed"))
    assert other.actions == frozenset()  # a miss of another action is not a repeat
    assert Refusals().after(None) == Refusals()


def test_new_information_or_a_changed_world_frees_what_waits_for_it():
    wide = Refusals().after(ActionOutcome(pick("c"), False, failure="too_wide"))
    stuck = Refusals().after(ActionOutcome(pick("c"), False, failure="planning_timeout"))
    moved = ActionOutcome(place("a", "table"), True)  # another object moved: the world changed
    assert wide.after(moved).actions == {pick("c")}  # too wide is c's own estimate
    assert stuck.after(moved).actions == frozenset()  # the path may be free now
    assert stuck.after(ActionOutcome(look("a"), True)).actions == {pick("c")}  # a look moves nothing
    assert wide.after(ActionOutcome(look("c"), True)).actions == frozenset()  # c's estimate renewed
    assert wide.after(ActionOutcome(look("c"), False, failure="collision")).actions == {pick("c")}


def test_the_planner_leaves_barred_actions_out():
    state = SymbolicState.from_atoms(OBJS, [On("d", "c")])
    first = plan(state, GOAL).plan
    assert first[0] == pick("d")
    other = plan(state, (On("a", "b"),), barred={place("a", "b")})
    assert other.status == "unsolvable" and "place(a, b)" in other.reason
    # b covered by d, the goal On(a, b): d may go to the table or onto c; barring one gives the other
    covered = SymbolicState.from_atoms(OBJS, [On("d", "b")])
    assert plan(covered, (On("a", "b"),)).plan[:2] == (pick("d"), place("d", "table"))
    alt = plan(covered, (On("a", "b"),), barred={place("d", "table")}).plan
    assert alt[:2] == (pick("d"), place("d", "c")) and len(alt) == 4
    assert plan(state, GOAL, timeout_s=None).plan == first  # no clock: expansions alone


@pytest.mark.parametrize("name", FAMILY)
def test_a_refused_pick_is_not_proposed_again_on_the_same_estimates(name):
    """d covers c: every plan starts with pick(d). Refused as unplannable, it is not
    proposed again while nothing new is known of d: the policy looks at d (or, unable to
    look, stops and says why); after a closer look at d it is proposed again."""
    b = located([On("d", "c")])
    p = make_policy(name)
    p.reset(OBJS, GOAL, 0)
    d1 = p.act(b)
    assert d1.action == pick("d")
    d2 = p.act(b, ActionOutcome(pick("d"), False, failure="planning_timeout"))
    assert d2.action != pick("d") and d2.info["refused"] == ["pick(d) (planning_timeout)"]
    if p.config.info_gathering:
        assert d2.action == look("d") and "no plan avoids the refused" in d2.reason
        d3 = p.act(b, ActionOutcome(look("d"), True))
        assert d3.action == pick("d") and "refused" not in d3.info
    else:
        assert d2.action is None and "nothing left that could free them" in d2.reason


def test_the_planner_takes_another_support_over_a_refused_place():
    """Holding d, which covered b: place(d, table) refused (no free spot) leaves d on c,
    the other support the goal On(a, b) allows."""
    p = make_policy("nesy")
    p.reset(OBJS, (On("a", "b"),), 0)
    assert p.act(located([On("d", "b")])).action == pick("d")
    d = p.act(located([]), ActionOutcome(pick("d"), True))
    assert d.action == place("d", "table")
    d = p.act(located([]), ActionOutcome(place("d", "table"), False, failure="no_free_spot"))
    assert d.action == place("d", "c") and "optimal plan" in d.reason


def test_a_refused_place_of_the_held_object_puts_it_down_for_a_new_grasp():
    """Holding b: place(b, c), the only way to the goal, is unplannable; putting b down
    changes the world, which frees it, and the next pick grasps b anew."""
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    p.act(located([]))
    d = p.act(located([]), ActionOutcome(pick("b"), True))
    assert d.action == place("b", "c")
    d = p.act(located([]), ActionOutcome(place("b", "c"), False, failure="planning_timeout"))
    assert d.action == place("b", "table") and "changes the world" in d.reason
    d = p.act(located([]), ActionOutcome(place("b", "table"), True))
    assert d.action == pick("b") and not p.refusals.barred
    # the new grasp does not help: no second put-down for the same place, a look at c instead
    d = p.act(located([]), ActionOutcome(pick("b"), True))
    assert d.action == place("b", "c")
    d = p.act(located([]), ActionOutcome(place("b", "c"), False, failure="planning_timeout"))
    assert d.action == look("c") and "renews the estimate" in d.reason


@pytest.mark.parametrize("name", FAMILY)
def test_no_episode_ends_on_ten_refusals_in_a_row(name):
    """A skill that never finds a path to d: the policies stop, saying why, well before
    ten refusals in a row (the looks in between renew d's estimate, and are bounded)."""
    b = located([On("d", "c")])
    p = make_policy(name, max_retries=6)
    p.reset(OBJS, GOAL, 0)
    last, run, longest, actions = None, 0, 0, 0
    for _ in range(40):
        d = p.act(b, last)
        if d.action is None:
            break
        actions += 1
        refused = d.action == pick("d")
        run = run + 1 if refused else 0
        longest = max(longest, run)
        last = ActionOutcome(d.action, not refused, failure="planning_timeout" if refused else None)
    assert d.action is None and "refused" in d.reason and longest < 10 and actions < 20
    assert d.info["goal_p"] == {"On(a, b)": pytest.approx(0.03), "On(b, c)": pytest.approx(0.03)}


def test_information_actions_the_skills_refused_are_not_taken_again():
    b = located([On("d", "c")])
    on = np.array(b.probs[Relation.ON], copy=True)
    on[3, 2] = 0.55  # is c covered? a closer look is worth it
    b = b.with_probs({**b.probs, Relation.ON: on})
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    first = p.act(b).action
    assert first.kind is ActionKind.LOOK_CLOSER
    second = p.act(b, ActionOutcome(first, False, failure="unreachable")).action
    assert second != first


def test_a_refused_object_lost_is_searched_for_and_found_again_is_new_information():
    """pick(d) unplannable, and the perception loses d after the attempt: no look can be
    aimed at d, so nesy searches for it; found again, d comes with a new estimate, which
    frees its pick."""
    b = located([On("d", "c")])
    lost = ProbabilisticSymbolicState(OBJS, b.probs, {o: e for o, e in b.estimates.items() if o != "d"})
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    assert p.act(b).action == pick("d")
    d = p.act(lost, ActionOutcome(pick("d"), False, failure="planning_timeout"))
    assert d.action.kind is ActionKind.LOOK_CLOSER and d.action != look("d")
    assert "no plan avoids the refused" in d.reason and "searching for d" in d.reason
    assert p.refusals.actions == {pick("d")}
    found = p.act(b, ActionOutcome(d.action, True))
    assert found.action == pick("d") and not p.refusals.barred
    assert Refusals().after(ActionOutcome(pick("d"), False, failure="too_wide")).renewed(frozenset("d")) == Refusals()
