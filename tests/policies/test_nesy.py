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
    full = make_policy("nesy")  # holding a: the skills refuse a push with a full hand
    full.reset(objs, GOAL, 0)
    assert full.act(b, ActionOutcome(SymbolicAction(ActionKind.PICK, ("a",)), True)).action.kind is ActionKind.LOOK_CLOSER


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
    lifted = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, [Clear("a")]))
    d2 = p.act(lifted, ActionOutcome(d1.action, True))
    assert d2.action == SymbolicAction(ActionKind.PLACE, ("d", "table")) and "emptying the hand" in d2.reason
    d3 = p.act(lifted, ActionOutcome(d2.action, True))
    assert d3.action is None and d3.info["goal_p"] == {"Clear(a)": 1.0}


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
    """The plan starts with pick(b), but the perception never found b: nesy searches for
    it, looking closer at located objects (whose wrist views may show b), never at b
    itself, each once, then pushing the one it may push (d: not a goal object) off the
    line of sight, and gives up only when that search is exhausted; the ablations, which
    have no information action, stop and say why instead of repeating an action the
    skills reject."""
    b = unseen(belief({}), "b")
    nesy = make_policy("nesy")
    nesy.reset(OBJS, GOAL, 0)
    taken = []
    last = None
    for _ in range(8):
        d = nesy.act(b, last)
        if d.action is None:
            break
        assert d.action.kind.informative and "b" not in d.action.args
        taken.append(d.action)
        last = ActionOutcome(d.action, success=True)
    assert len(set(taken)) == len(taken) == 4  # every located object looked at once, then one push
    assert {a.args[0] for a in taken[:3]} == {"a", "c", "d"} and all(a.kind is ActionKind.LOOK_CLOSER for a in taken[:3])
    assert taken[3] == SymbolicAction(ActionKind.PUSH_OBSTACLE, ("d", "c"))
    assert d.action is None and "not located" in d.reason and "'b'" in d.reason and "search exhausted" in d.reason
    assert d.info["search"]["lost"] == "b" and len(d.info["search"]["done"]) == 4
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
    assert "not located" in d.reason and "searching for b" in d.reason
    noinfo = make_policy("nesy-noinfo")
    noinfo.reset(OBJS, GOAL, 0)
    assert noinfo.act(b).action is None


def test_a_stop_needs_every_goal_atom_above_tau_stop():
    """The certain state (tau_plan 0.7) has the goal, but On(a, b) holds with p 0.8 only:
    nesy looks at its objects before it stops (and stops once the information budget is
    spent, saying so); a stop records the goal's probabilities it stopped on. nesy-noinfo
    cannot look: it stops at once, recording them and saying the goal is below tau_stop."""
    b = belief({("a", "b"): 0.8, ("b", "c"): 0.97})
    p = make_policy("nesy", max_retries=2)
    p.reset(OBJS, GOAL, 0)
    looks, last = [], None
    for _ in range(4):
        d = p.act(b, last)
        if d.action is None:
            break
        assert d.action.kind is ActionKind.LOOK_CLOSER and d.action.args[0] in ("a", "b")
        assert "below tau_stop 0.9: On(a, b) 0.80" in d.reason
        looks.append(d.action)
        last = ActionOutcome(d.action, True)
    assert len(looks) == 2 and d.action is None and "no information action left" in d.reason
    assert d.info["goal_p"] == {"On(a, b)": 0.8, "On(b, c)": 0.97}
    sure = make_policy("nesy", tau_stop=0.75)
    sure.reset(OBJS, GOAL, 0)
    d = sure.act(b)
    assert d.action is None and d.reason == "goal holds in the certain state" and d.info["goal_p"]["On(a, b)"] == 0.8
    noinfo = make_policy("nesy-noinfo")
    noinfo.reset(OBJS, GOAL, 0)
    d = noinfo.act(b)
    assert d.action is None and "below tau_stop" in d.reason and "information gathering is off" in d.reason
    assert d.info["goal_p"] == {"On(a, b)": 0.8, "On(b, c)": 0.97}
    with pytest.raises(ValueError, match="tau_stop"):
        make_policy("nesy", tau_stop=0.4)


def _scene(lost=()):
    """b stands on e; a and a tall d are b's neighbours, c stands farther off. Certain
    atoms (as belief memory keeps them), no estimate of the ``lost`` objects."""
    objs = ("a", "b", "c", "d", "e")
    base = belief({("b", "e"): 0.97}, objs=objs)
    cube = (0.05, 0.05, 0.05)
    est = {"a": ObjectEstimate("a", (0.0, 0.0, 0.03), cube), "b": ObjectEstimate("b", (0.0, 0.1, 0.08), cube),
           "e": ObjectEstimate("e", (0.0, 0.1, 0.03), cube), "c": ObjectEstimate("c", (0.0, 0.35, 0.03), cube),
           "d": ObjectEstimate("d", (0.0, 0.22, 0.06), (0.05, 0.05, 0.12))}
    return ProbabilisticSymbolicState(objs, base.probs, {o: e for o, e in est.items() if o not in lost})


def test_a_lost_object_is_searched_for_where_it_could_be_hidden():
    """b was seen on e beside a and a taller d; then the perception lost it. nesy looks at
    e (under it), a and d (its neighbours, nearest first), pushes d (taller than b, free,
    no goal object) off the line of sight to where b stood, looks at c (farther off), and
    only then gives up, saying the search is exhausted."""
    p = make_policy("nesy")
    p.reset(_scene().objects, GOAL, 0)
    first = p.act(_scene())
    assert first.action == SymbolicAction(ActionKind.PICK, ("b",))
    last = ActionOutcome(first.action, False, failure="grasp_missed")
    taken = []
    for _ in range(8):
        d = p.act(_scene(lost=("b",)), last)
        if d.action is None:
            break
        assert "searching for b" in d.reason
        taken.append(str(d.action))
        last = ActionOutcome(d.action, True)
    assert taken == ["look_closer(e)", "look_closer(a)", "look_closer(d)", "push_obstacle(d, e)", "look_closer(c)"]
    assert "search exhausted: b not found after" in d.reason and d.info["search"]["done"] == taken
    # found again, the search ends: b's pick is back
    assert p.act(_scene(), last).action == SymbolicAction(ActionKind.PICK, ("b",)) and "b" not in p.searched


def test_the_search_is_bounded_and_off_without_information_gathering():
    p = make_policy("nesy", search_actions=2)
    p.reset(_scene().objects, GOAL, 0)
    p.act(_scene())
    last = ActionOutcome(SymbolicAction(ActionKind.PICK, ("b",)), False, failure="grasp_missed")
    for _ in range(2):
        d = p.act(_scene(lost=("b",)), last)
        last = ActionOutcome(d.action, True)
    d = p.act(_scene(lost=("b",)), last)
    assert d.action is None and "search exhausted" in d.reason and len(d.info["search"]["done"]) == 2
    noinfo = make_policy("nesy-noinfo")
    noinfo.reset(_scene().objects, GOAL, 0)
    d = noinfo.act(_scene(lost=("b",)))
    assert d.action is None and "no search" in d.reason


def test_search_plan_orders_by_what_could_hide_the_object():
    from nesy_maniskill.policies.lost_objects import LastSeen, search_plan

    seen = LastSeen.of(_scene(), "b")
    assert seen.stacked_with == {"e"} and seen.estimate.position == (0.0, 0.1, 0.08)
    lost = _scene(lost=("b",))
    order = [str(a) for a in search_plan(lost, "b", seen, unpushable=frozenset("abc"))]
    assert order == ["look_closer(e)", "look_closer(a)", "look_closer(d)", "push_obstacle(d, e)", "look_closer(c)"]
    assert "push_obstacle(d, e)" not in map(str, search_plan(lost, "b", seen, unpushable=frozenset("abcd")))
    held = [str(a) for a in search_plan(lost, "b", seen, holding="e")]
    assert held == ["look_closer(a)", "look_closer(d)", "look_closer(c)"]  # no push with a full hand
    # never seen: e (believed under it) first, then every located object, tallest first,
    # then pushes of the free ones
    never = [str(a) for a in search_plan(lost, "b", None, unpushable=frozenset("abc"))]
    assert never[:4] == ["look_closer(e)", "look_closer(d)", "look_closer(a)", "look_closer(c)"]
    assert never[4:] == ["push_obstacle(d, e)"]  # off the line of sight to its nearest neighbour
