"""The stacking POMDP: beliefs from perception, the four models, bounds, and both solvers."""

import itertools
import random
from collections import Counter

import numpy as np
import pytest

from nesy_maniskill.jobs.bench.pomdp import blurred_belief
from nesy_maniskill.planning import apply, plan
from nesy_maniskill.planning.random_problems import random_problem
from nesy_maniskill.planning.search import PlanStatus
from nesy_maniskill.policies.pomdp import (
    DESPOT,
    POMCP,
    POMDP,
    Agent,
    StackingModelConfig,
    StackingWorld,
    on_confusion_rates,
)
from nesy_maniskill.policies.pomdp.stacking_models import FAILED, StackingPOMDP
from nesy_maniskill.policies.pomdp.stacking_world import HELD, TABLE_ID
from nesy_maniskill.symbolic import (
    TABLE,
    ActionKind,
    Clear,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicAction,
    SymbolicState,
)

OBJS = ("a", "b", "c", "d")
GOAL = (On("a", "b"), On("b", "c"))


def act(kind, *args):
    return SymbolicAction(ActionKind(kind), args)


def certain(objs, atoms, **est):
    return ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(objs, atoms), estimates=est)


def consistent(s):
    supports = [y for y in s if y >= 0]
    if len(supports) != len(set(supports)) or sum(y == HELD for y in s) > 1:
        return False
    for x in range(len(s)):
        seen, y = set(), s[x]
        while y >= 0:
            if y == x or y in seen:
                return False
            seen.add(y)
            y = s[y]
    return all(s[y] != HELD for y in supports)


# ---------------------------------------------------------------------- beliefs
def test_certain_belief_gives_one_configuration():
    world = StackingWorld(OBJS, GOAL)
    belief = world.particle_belief(certain(OBJS, [On("d", "c"), On("b", "a")]), 200,
                                   np.random.default_rng(0))
    assert set(belief.particles) == {(TABLE_ID, 0, TABLE_ID, 2)}
    held = world.particle_belief(certain(OBJS, [On("d", "c"), On("b", "a")]), 50,
                                 np.random.default_rng(0), holding="b")
    assert set(held.particles) == {(TABLE_ID, HELD, TABLE_ID, 2)}  # b's On atoms ignored


def test_particles_are_consistent_and_follow_the_product_of_odds():
    """Against exact enumeration: P(config) ~ prod_i odds(On(i, below(i))) over consistent ones."""
    objs = ("a", "b", "c")
    rng = np.random.default_rng(1)
    on = rng.uniform(0.05, 0.9, (3, 3))
    np.fill_diagonal(on, 0)
    base = certain(objs, [])
    belief = base.with_probs({**base.probs, Relation.ON: on})
    world = StackingWorld(objs, (On("a", "b"),))
    particles = world.particle_belief(belief, 40_000, rng)
    assert all(consistent(s) for s in particles.particles)

    odds = on / (1 - on)
    exact = {}
    for s in itertools.product(range(-1, 3), repeat=3):
        if any(s[i] == i for i in range(3)) or not consistent(s):
            continue
        exact[s] = np.prod([odds[i, s[i]] if s[i] >= 0 else 1.0 for i in range(3)])
    z = sum(exact.values())
    got = particles.histogram()
    assert set(got) <= set(exact)
    for s, w in exact.items():
        assert got.get(s, 0.0) == pytest.approx(w / z, abs=0.01), s


def test_blurred_beliefs_stay_consistent_with_a_held_object():
    rng = random.Random(3)
    for n in (5, 8):
        prob = random_problem(rng, n, hold_prob=1.0)
        world = StackingWorld(prob.state.objects, prob.goal)
        belief = world.particle_belief(blurred_belief(prob.state, rng, blur=0.45, spurious=6), 500,
                                       np.random.default_rng(0), holding=prob.holding)
        h = prob.state.objects.index(prob.holding)
        assert all(consistent(s) and s[h] == HELD for s in belief.particles)
        assert len(set(belief.particles)) > 1


# ---------------------------------------------------------------------- models
def test_transitions_rewards_and_failures():
    cfg = StackingModelConfig(pick_fail=0.0, place_fail=0.0)
    world = StackingWorld(OBJS, GOAL, cfg)
    m = StackingPOMDP.of(world, certain(OBJS, [On("d", "c")]))
    s = world.config_of(SymbolicState.from_atoms(OBJS, [On("d", "c")]))
    rng = random.Random(0)
    aid = world.action_id
    unsafe = m.step(s, aid[act("pick", "c")], rng)  # d stands on c
    assert unsafe == (s, 0, -11.0, False)
    held, ok, r, _ = m.step(s, aid[act("pick", "d")], rng)
    assert held == (TABLE_ID, TABLE_ID, TABLE_ID, HELD) and ok == 1 and r == -1.0
    onto_full = (TABLE_ID, 0, HELD, TABLE_ID)  # b on a, holding c
    assert m.step(onto_full, aid[act("place", "c", "a")], rng)[:3] == (onto_full, 0, -11.0)
    # the last place completes the goal: +100, terminal
    s2 = (HELD, 2, TABLE_ID, TABLE_ID)
    done = m.step(s2, aid[act("place", "a", "b")], rng)
    assert done == ((1, 2, TABLE_ID, TABLE_ID), 1, 99.0, True)
    assert m.policy.actions(held) == world.places[3]
    assert {world.actions[a] for a in m.policy.actions(s)} == (
        {act("pick", o) for o in OBJS} | {act("look_closer", o) for o in OBJS})
    always = StackingPOMDP.of(StackingWorld(OBJS, GOAL, StackingModelConfig(pick_fail=0.5)), certain(OBJS, []))
    outcomes = Counter(always.step(s, aid[act("pick", "a")], rng)[1] for _ in range(2000))
    assert outcomes[0] == pytest.approx(1000, abs=120)


def test_look_observations_are_a_distribution_that_sampling_follows():
    cfg = StackingModelConfig(on_false_positive=0.2, on_false_negative=0.3)
    world = StackingWorld(OBJS, GOAL, cfg)
    hidden = {o: ObjectEstimate(o, (0, 0, 0), (0.05,) * 3, 0.0, 0.2 if o == "c" else 1.0)
              for o in OBJS}
    m = StackingPOMDP.of(world, certain(OBJS, [On("d", "c")], **hidden))
    s = (TABLE_ID, TABLE_ID, TABLE_ID, 2)  # d on c
    rng = random.Random(0)
    for target in ("c", "a"):
        a = world.action_id[act("look_closer", target)]
        codes = range(-1, (len(OBJS) + 1) ** 2)
        probs = {o: m.observation.probability(o, s, a) for o in codes}
        assert sum(probs.values()) == pytest.approx(1.0)
        counts = Counter(m.observation.sample(s, a, rng) for _ in range(20_000))
        for o, p in probs.items():
            assert counts[o] / 20_000 == pytest.approx(p, abs=0.01)
    look_c = world.action_id[act("look_closer", "c")]
    look_a = world.action_id[act("look_closer", "a")]
    truth_c = (TABLE_ID + 1) * 5 + (3 + 1)  # c on the table, d on c
    assert m.observation.probability(truth_c, s, look_c) == pytest.approx(0.8 * 0.7)  # occluded
    truth_a = 0 * 5 + 0  # a on the table, nothing on a
    assert m.observation.probability(truth_a, s, look_a) == pytest.approx((1 - 0.2 * 0.3) ** 2)


def test_fused_step_equals_the_composed_models():
    rng = random.Random(5)
    prob = random_problem(rng, 5, hold_prob=0.5)
    world = StackingWorld(prob.state.objects, prob.goal, StackingModelConfig(pick_fail=0.3,
                                                                           place_fail=0.3))
    belief = blurred_belief(prob.state, rng, blur=0.4, spurious=4)
    fused = StackingPOMDP.of(world, belief, prob.holding)
    composed = POMDP(fused.transition, fused.observation, fused.reward, fused.policy)
    particles = world.particle_belief(belief, 300, np.random.default_rng(0), prob.holding)
    states = [s for s in set(particles.particles) if not world.goal_holds(s)]
    checked = 0
    for s in states:
        for a in list(fused.policy.actions(s)) + list(world.picks):
            if (HELD in s) != (world.kind[a] == 1):
                continue  # only what the hand allows
            for seed in range(3):
                assert fused.step(s, a, random.Random(seed)) == composed.step(s, a, random.Random(seed))
                checked += 1
    assert checked > 100


def test_pushes_need_an_occluded_target_and_a_free_obstacle():
    objs = ("a", "b", "c", "e")
    est = {o: ObjectEstimate(o, (0, 0, 0), (0.05,) * 3, 0.0, 0.1 if o == "c" else 1.0) for o in objs}
    base = certain(objs, [], **est)
    close = np.array(base.probs[Relation.CLOSE_TO], copy=True)
    close[2, 3] = close[3, 2] = 0.9
    belief = base.with_probs({**base.probs, Relation.CLOSE_TO: close})
    world = StackingWorld(objs, (On("a", "b"),))
    m = StackingPOMDP.of(world, belief)
    push = world.action_id[act("push_obstacle", "e", "c")]
    assert push in m.policy.actions((TABLE_ID,) * 4)
    assert len([a for a in m.policy.actions((TABLE_ID,) * 4) if world.kind[a] == 3]) == 1
    on_e = (TABLE_ID, TABLE_ID, TABLE_ID, 0)  # e stands on a: not free to push
    assert m.step(on_e, push, random.Random(0))[1:3] == (FAILED, -11.0)


def test_goal_clear_and_table_atoms():
    world = StackingWorld(OBJS, (On("a", TABLE), Clear("c")))
    assert world.goal_holds((TABLE_ID, TABLE_ID, TABLE_ID, TABLE_ID))
    assert not world.goal_holds((TABLE_ID, TABLE_ID, HELD, TABLE_ID))  # a held c is not clear
    assert not world.goal_holds((TABLE_ID, 2, TABLE_ID, TABLE_ID))
    assert not world.goal_holds((1, TABLE_ID, TABLE_ID, TABLE_ID))
    with pytest.raises(ValueError, match="cannot be reached"):
        StackingWorld(OBJS, (On("a", "b"), On("b", "a")))


@pytest.mark.parametrize("n", [3, 5, 7])
def test_greedy_solves_and_the_bound_is_admissible(n):
    rng = random.Random(n)
    for _ in range(15):
        prob = random_problem(rng, n, clear_prob=0.5, table_prob=0.3, hold_prob=0.3)
        world = StackingWorld(prob.state.objects, prob.goal)
        s = world.config_of(prob.state, prob.holding)
        # the planner's 1 s default budget covers parsing the domain: a loaded machine runs it out
        result = plan(prob.state, prob.goal, prob.holding, timeout_s=120.0)
        assert result.status is PlanStatus.SOLVED, result.reason
        optimal = len(result.plan)
        assert world.actions_needed(s) <= optimal
        steps, state, holding = 0, prob.state, prob.holding
        while not world.goal_holds(world.config_of(state, holding)):
            action = world.actions[world.greedy(world.config_of(state, holding))]
            state, holding = apply(action, state, holding)  # the planner's own semantics
            steps += 1
            assert steps <= 2 * optimal
        ub = world.upper_bound(s, 30, 0.95)
        reached = -sum(0.95**t for t in range(optimal)) + 0.95 ** (optimal - 1) * 100
        assert ub >= reached - 1e-9


def test_on_confusion_rates_from_validation_pairs():
    truth = SymbolicState.from_atoms(OBJS, [On("a", "b"), On("c", "d")])
    base = certain(OBJS, [])
    on = np.zeros((4, 4))
    on[0, 1] = 0.9  # found
    on[2, 3] = 0.2  # missed
    on[1, 0] = 0.8  # spurious, one of the 10 false atoms
    belief = base.with_probs({**base.probs, Relation.ON: on})
    fp, fn = on_confusion_rates([belief], [truth])
    assert fp == pytest.approx(0.1) and fn == pytest.approx(0.5)


# ---------------------------------------------------------------------- solvers
CERTAIN_PROBLEMS = [
    (OBJS, [On("d", "c")], GOAL),
    (OBJS, [On("a", "b"), On("b", "c")], (On("c", "a"),)),
    (("a", "b", "c", "d", "e"), [On("e", "a"), On("c", "b")], (On("a", "b"), On("d", "a"))),
    (("a", "b", "c", "d", "e"), [On("b", "a"), On("c", "b")], (On("a", "c"), Clear("d"))),
]


def _is_optimal_first(state, goal, action, holding=None):
    best = len(plan(state, goal, holding).plan)
    after, held = apply(action, state, holding)
    return len(plan(after, goal, held).plan) == best - 1


@pytest.mark.parametrize("objs, atoms, goal", CERTAIN_PROBLEMS)
def test_both_solvers_take_an_optimal_first_action_on_a_certain_belief(objs, atoms, goal):
    state = SymbolicState.from_atoms(objs, atoms)
    world = StackingWorld(objs, goal)
    belief = world.particle_belief(ProbabilisticSymbolicState.from_state(state), 100,
                                   np.random.default_rng(0))
    model = StackingPOMDP.of(world, ProbabilisticSymbolicState.from_state(state))
    pomcp = POMCP(exploration_const=50, sims=3000, seed=1)
    chosen = world.actions[pomcp.plan(Agent(model, belief))]
    assert _is_optimal_first(state, goal, chosen), chosen
    despot = DESPOT(lambda s, k: world.upper_bound(s, k, 0.95), scenarios=30, trials=30, seed=1)
    chosen = world.actions[despot.plan(Agent(model, belief))]
    assert _is_optimal_first(state, goal, chosen), chosen


def test_goal_needs_an_empty_hand():
    """Clear(a) holds once the block covering it is picked, but the task is done only
    after it is put down (the env scores success with the hand empty)."""
    world = StackingWorld(("a", "b", "c", "d"), (Clear("a"), On("b", "c")))
    assert world.goal_holds((TABLE_ID, 2, TABLE_ID, TABLE_ID))
    holding_d = (TABLE_ID, 2, TABLE_ID, HELD)
    assert not world.goal_holds(holding_d)
    assert world.actions_needed(holding_d) == 1  # put d down
    assert world.actions[world.greedy(holding_d)].kind is ActionKind.PLACE
