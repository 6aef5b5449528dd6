"""The NeSy policy family on hand-written beliefs (no simulator)."""

import numpy as np
import pytest

from nesy_maniskill.policies import available_policies, load_policy_config, make_policy
from nesy_maniskill.policies.symbols import certain_stacking_state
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


def belief(on_probs, visibility=None, objs=OBJS, close=()) -> ProbabilisticSymbolicState:
    base = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(objs, []), p_true=0.97, p_false=0.03)
    probs = {r: np.array(v, copy=True) for r, v in base.probs.items()}
    for (x, y), p in on_probs.items():
        probs[Relation.ON][objs.index(x), objs.index(y)] = p
    for x, y in close:
        probs[Relation.CLOSE_TO][objs.index(x), objs.index(y)] = 0.95
        probs[Relation.CLOSE_TO][objs.index(y), objs.index(x)] = 0.95
    vis = visibility or {}
    est = {o: ObjectEstimate(o, (0.0, 0.1 * i, 0.03), (0.05, 0.05, 0.05), 0.0, vis.get(o, 1.0)) for i, o in enumerate(objs)}
    return ProbabilisticSymbolicState(objs, probs, est)


def test_registry_and_errors():
    assert {"nesy", "nesy-noinfo", "symbolic-threshold", "oracle"} <= set(available_policies())
    with pytest.raises(ValueError, match="valid choices"):
        make_policy("dqn")
    with pytest.raises(ValueError, match="tau_plan"):
        make_policy("nesy", tau_plan=0.3)
    with pytest.raises(ValueError, match="bad settings"):
        make_policy("nesy", colour="red")


def test_shipped_config_loads():
    """The tuned settings (eval/tuning_nesy.yaml): belief memory at tau 0.73, six information
    actions at most; nesy-paper keeps the paper's memory-less loop whatever the file says."""
    settings = load_policy_config("policies/nesy.yaml")
    config = make_policy("nesy", **settings).config
    assert (config.tau_plan, config.belief_memory, config.max_retries) == (0.73, 0.5, 6)
    assert make_policy("nesy-paper", **settings).config.belief_memory == 0.0


def test_certain_state_is_consistent():
    b = belief({("a", "b"): 0.9, ("a", "c"): 0.8, ("d", "b"): 0.85, ("b", "a"): 0.75})
    s = certain_stacking_state(b, 0.7)
    assert s.atoms == frozenset({On("a", "b")})  # the rest contradict the most probable atom


def test_certain_belief_acts_on_the_optimal_plan():
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    d = p.act(belief({}))
    assert d.action == SymbolicAction(ActionKind.PICK, ("b",))
    assert "optimal plan" in d.reason and d.plan_ms > 0
    # the decision carries the plan it acts on, the same one its info records
    assert d.plan[0] == d.action and [str(a) for a in d.plan] == d.info["plan"]


def test_uncertain_critical_on_triggers_look_closer_only_with_information_gathering():
    b = belief({("d", "c"): 0.55})  # is c covered? the plan must put b on c
    nesy = make_policy("nesy")
    nesy.reset(OBJS, GOAL, 0)
    d = nesy.act(b)
    assert d.action == SymbolicAction(ActionKind.LOOK_CLOSER, ("c",)) or d.action == SymbolicAction(ActionKind.LOOK_CLOSER, ("d",))
    assert "critical" in d.reason
    noinfo = make_policy("nesy-noinfo")
    noinfo.reset(OBJS, GOAL, 0)
    assert not noinfo.act(b).action.kind.informative


def test_retries_are_bounded():
    b = belief({("d", "c"): 0.55})
    p = make_policy("nesy", max_retries=3)
    p.reset(OBJS, GOAL, 0)
    kinds = []
    last = None
    for _ in range(6):
        d = p.act(b, last)
        kinds.append(d.action.kind)
        last = ActionOutcome(d.action, success=True)
        if not d.action.kind.informative:
            break
    assert kinds[:3] == [ActionKind.LOOK_CLOSER] * 3
    assert not kinds[3].informative


def test_hidden_object_gets_a_push_when_a_neighbour_is_close():
    objs = ("a", "b", "c", "d", "e")
    b = belief({("d", "c"): 0.5}, visibility={"c": 0.2, "d": 0.2}, objs=objs, close=[("e", "c")])
    p = make_policy("nesy")
    p.reset(objs, GOAL, 0)
    d = p.act(b)
    assert d.action == SymbolicAction(ActionKind.PUSH_OBSTACLE, ("e", "c"))
    look = make_policy("nesy", occluded_below=0.0)  # pushes disabled: a closer look instead
    look.reset(objs, GOAL, 0)
    assert look.act(b).action.kind is ActionKind.LOOK_CLOSER


def test_oracle_perception_never_gathers_information():
    p = make_policy("oracle")
    assert p.needs_oracle_perception
    p.reset(OBJS, GOAL, 0)
    certain = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, [On("d", "c")]))
    d = p.act(certain)
    assert not d.action.kind.informative


def test_skill_failure_triggers_replanning():
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    d1 = p.act(belief({}))
    failed = ActionOutcome(d1.action, success=False, failure="grasp_slipped")
    d2 = p.act(belief({}), failed)
    assert "failed (grasp_slipped)" in d2.reason
    assert d2.action == d1.action  # replanned from the same state: pick b again


def test_goal_reached_stops():
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    done = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, [On("a", "b"), On("b", "c")]))
    d = p.act(done)
    assert d.action is None and "goal holds" in d.reason


def test_threshold_policy_runs_its_plan_open_loop():
    p = make_policy("symbolic-threshold")
    p.reset(OBJS, GOAL, 0)
    d1 = p.act(belief({}))
    d2 = p.act(belief({("d", "c"): 0.9}), ActionOutcome(d1.action, True))  # belief changed, plan did not
    assert d2.reason == "next step of the open-loop plan"
    assert d2.action == SymbolicAction(ActionKind.PLACE, ("b", "c")) == d1.plan[1]
    assert d2.plan == ()  # reused the first decision's plan, made no new one


def test_goal_reached_with_object_in_hand_puts_it_down():
    from nesy_maniskill.symbolic import Clear

    p = make_policy("nesy")
    p.reset(OBJS, (Clear("a"),), 0)
    covered = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, [On("d", "a")]))
    d1 = p.act(covered)
    assert d1.action == SymbolicAction(ActionKind.PICK, ("d",))
    lifted = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, []))
    d2 = p.act(lifted, ActionOutcome(d1.action, True))
    assert d2.action == SymbolicAction(ActionKind.PLACE, ("d", "table")) and "emptying the hand" in d2.reason
    d3 = p.act(lifted, ActionOutcome(d2.action, True))
    assert d3.action is None


def _stack_b_on_c(policy):
    """Run pick(b), place(b, c) on certain beliefs, then return the decision after a
    perception that does not confirm On(b, c) (p 0.6, below tau_plan 0.7)."""
    policy.reset(OBJS, GOAL, 0)
    last = None
    for expected in (SymbolicAction(ActionKind.PICK, ("b",)), SymbolicAction(ActionKind.PLACE, ("b", "c"))):
        d = policy.act(belief({}), last)
        assert d.action == expected
        last = ActionOutcome(d.action, True)
    return policy.act(belief({("b", "c"): 0.6}), last)


def test_belief_memory_keeps_a_finished_step_that_one_noisy_look_does_not_confirm():
    memoryless = _stack_b_on_c(make_policy("nesy-noinfo"))
    assert memoryless.action == SymbolicAction(ActionKind.PICK, ("b",))  # undoes the place
    carried = _stack_b_on_c(make_policy("nesy-noinfo", belief_memory=0.5))
    assert carried.action == SymbolicAction(ActionKind.PICK, ("a",))  # goes on with the plan
    # Contrary evidence still wins: a confident "not on" overrides the carried effect.
    p = make_policy("nesy-noinfo", belief_memory=0.5)
    _stack_b_on_c(p)
    assert p.carried.prob(On("b", "c")) > 0.9
    d = p.act(belief({("b", "c"): 0.001}), ActionOutcome(SymbolicAction(ActionKind.PICK, ("a",)), False, failure="grasp_missed"))
    assert d.action == SymbolicAction(ActionKind.PICK, ("b",))


def test_belief_memory_settings_are_checked():
    with pytest.raises(ValueError, match=r"belief_memory must lie in \[0, 1\)"):
        make_policy("nesy", belief_memory=1.0)
    with pytest.raises(ValueError, match=r"effect_confidence must lie in \(0.5, 1\)"):
        make_policy("nesy", effect_confidence=0.4)


def unseen(b: ProbabilisticSymbolicState, *names: str) -> ProbabilisticSymbolicState:
    """``b`` as a perception that did not find ``names``: 0.5 about them, no estimate."""
    probs = {r: np.array(v, copy=True) for r, v in b.probs.items()}
    for n in names:
        i = b.index(n)
        for p in probs.values():
            if p.ndim == 1:
                p[i] = 0.5
            else:
                p[i, :] = p[:, i] = 0.5
                p[i, i] = 0.0
    return ProbabilisticSymbolicState(b.objects, probs, {o: e for o, e in b.estimates.items() if o not in names})


def test_unlocated_objects_are_never_acted_on():
    """The plan starts with pick(b), but the perception did not find b: nesy looks closer
    at a located object (whose wrist view may show b), never at b itself; the ablations,
    which have no information action, stop and say why instead of repeating an action
    the skills reject."""
    b = unseen(belief({}), "b")
    nesy = make_policy("nesy")
    nesy.reset(OBJS, GOAL, 0)
    looks = []
    last = None
    for _ in range(4):
        d = nesy.act(b, last)
        if d.action is None:
            break
        assert d.action.kind is ActionKind.LOOK_CLOSER and d.action.args[0] != "b"
        looks.append(d.action.args[0])
        last = ActionOutcome(d.action, success=True)
    assert len(set(looks)) == len(looks) == 3  # bounded by max_retries, a different object each time
    assert d.action is None and "not located" in d.reason and "'b'" in d.reason
    for name in ("nesy-noinfo", "symbolic-threshold"):
        p = make_policy(name)
        p.reset(OBJS, GOAL, 0)
        d = p.act(b)
        assert d.action is None and "not located" in d.reason


def test_open_loop_plan_drops_a_step_whose_object_was_lost():
    p = make_policy("symbolic-threshold")
    p.reset(OBJS, GOAL, 0)
    first = p.act(belief({}))
    assert first.action == SymbolicAction(ActionKind.PICK, ("b",)) and len(p.queue) == 3
    # b picked; the next step places it on c, which the perception no longer finds
    d = p.act(unseen(belief({}), "c"), ActionOutcome(first.action, success=True))
    assert d.action is None and "not located" in d.reason


def test_unlocated_names_what_an_action_needs():
    from nesy_maniskill.policies.base import unlocated

    b = unseen(belief({}), "c")
    assert unlocated(b, SymbolicAction(ActionKind.PLACE, ("a", "c"))) == ("c",)
    assert unlocated(b, SymbolicAction(ActionKind.PLACE, ("c", "table"))) == ()  # the held one needs none
    assert unlocated(b, SymbolicAction(ActionKind.PUSH_OBSTACLE, ("c", "d"))) == ("c",)
    symbolic = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, []))
    assert unlocated(symbolic, SymbolicAction(ActionKind.PICK, ("c",))) == ()  # no positions to check


def test_an_object_lost_with_certain_atoms_is_looked_for():
    """Belief memory can keep a lost object's atoms certain: no atom is uncertain, yet
    the plan's pick(b) cannot run, so nesy looks closer at a located object first."""
    full = belief({})
    b = ProbabilisticSymbolicState(OBJS, full.probs, {o: e for o, e in full.estimates.items() if o != "b"})
    p = make_policy("nesy")
    p.reset(OBJS, GOAL, 0)
    d = p.act(b)
    assert d.action.kind is ActionKind.LOOK_CLOSER and d.action.args[0] != "b"
    assert "not located" in d.reason and "wrist view" in d.reason
    noinfo = make_policy("nesy-noinfo")
    noinfo.reset(OBJS, GOAL, 0)
    assert noinfo.act(b).action is None


def test_refused_after_keeps_what_the_skills_refused_until_renewed():
    from nesy_maniskill.policies.base import refused_after

    pick = SymbolicAction(ActionKind.PICK, ("c",))
    refused = refused_after(frozenset(), ActionOutcome(pick, False, failure="too_wide"))
    assert refused == {pick}
    assert refused_after(refused, ActionOutcome(pick, False, failure="grasp_missed")) == {pick}
    assert refused_after(frozenset(), ActionOutcome(pick, False, failure="grasp_missed")) == frozenset()
    other = ActionOutcome(SymbolicAction(ActionKind.PLACE, ("a", "table")), True)
    assert refused_after(refused, other) == {pick}  # nothing about c renewed
    look = ActionOutcome(SymbolicAction(ActionKind.LOOK_CLOSER, ("c",)), True)
    assert refused_after(refused, look) == frozenset()


def test_refusals_are_skill_failures():
    from nesy_maniskill.policies.base import REFUSALS
    from nesy_maniskill.skills.config import Failure

    assert REFUSALS <= {f.value for f in Failure}  # a renamed failure must not silently stop blocking
