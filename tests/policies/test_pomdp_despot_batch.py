"""The batched DESPOT against the scalar one it replaced (``scalar_despot.py``, the oracle).

Two levels: the stacking POMDP's vectorised ``step_batch`` must give, row for row, what
its scalar ``step`` gives for the same state and random numbers (exactly); and the
batched search must reach the scalar search's root bounds and action for the same
scenarios and seed, on Tiger and on small stacking problems. Bounds are compared to
1e-9: the two add the same rewards in a different order (numpy sums, per-group
memoised sums), which moves the last bits of a float and nothing else.
"""

import random

import numpy as np
import pytest
from scalar_despot import ScalarDESPOT
from test_pomdp_stacking import OBJS, certain
from test_pomdp_tiger import DEPTH, DISCOUNT, tiger_agent

from nesy_maniskill.jobs.bench.pomdp import blurred_belief
from nesy_maniskill.planning.random_problems import random_problem
from nesy_maniskill.policies.pomdp import (
    DESPOT,
    Agent,
    ParticleBelief,
    StackingModelConfig,
    StackingWorld,
)
from nesy_maniskill.policies.pomdp.despot import STEP_DRAWS
from nesy_maniskill.policies.pomdp.framework import POMDP, Draws
from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
from nesy_maniskill.symbolic import ObjectEstimate, On, Relation

TOL = 1e-9


def _stacking(n, seed, cfg=None):
    """A random problem seen through a blurred belief, its model and live particles."""
    rng = random.Random(seed)
    prob = random_problem(rng, n, hold_prob=0.3)
    world = StackingWorld(prob.state.objects, prob.goal, cfg)
    belief = blurred_belief(prob.state, rng, blur=0.4, spurious=3)
    model = StackingPOMDP.of(world, belief, prob.holding)
    parts = world.particle_belief(belief, 300, np.random.default_rng(seed), prob.holding)
    live = [(s, w) for s, w in zip(parts.particles, parts.weights, strict=True) if not world.goal_holds(s)]
    return world, model, live


@pytest.mark.parametrize("n", [3, 4])
def test_step_batch_equals_the_scalar_step_row_by_row(n):
    """Every state of the particles x every action x 400 rows of uniforms, with failure
    and confusion rates high enough that every branch of the models is taken."""
    cfg = StackingModelConfig(pick_fail=0.3, place_fail=0.3, push_fail=0.3,
                              on_false_positive=0.3, on_false_negative=0.3)
    world, model, live = _stacking(n, seed=n, cfg=cfg)
    u = np.random.default_rng(0).random((400, STEP_DRAWS))
    generic = POMDP.step_batch  # the definition: one scalar step per row
    kinds, checked = set(), 0
    states = {s for s, _ in live}
    states |= {s[:x] + (-2,) + s[x + 1:] for s in states if -2 not in s for x in range(n) if x not in s}
    for s in states:
        for a in model.policy.actions(s):  # what the hand allows
            got = model.step_batch(s, a, u)
            want = generic(model, s, a, u)
            rows = [model.step(s, a, Draws(r)) for r in u.tolist()]
            for i, (nxt, obs, r, done) in enumerate(rows):
                j = got.which[i]
                assert (got.states[j], got.obs[i].item(), got.rewards[j], got.done[j]) == (nxt, obs, r, done)
            assert [want.states[j] for j in want.which] == [got.states[j] for j in got.which]
            kinds.add(world.kind[a])
            checked += 1
    assert kinds >= {0, 1, 2} and checked > 20


def test_pushes_and_occluded_looks_batch_like_the_scalar_step():
    """The push branch (free obstacle, failure draw, then a closer look at the target)."""
    cfg = StackingModelConfig(push_fail=0.4, on_false_positive=0.3, on_false_negative=0.3)
    objs = OBJS[:3] + ("e",)
    est = {o: ObjectEstimate(o, (0, 0, 0), (0.05,) * 3, 0.0, 0.1 if o == "c" else 1.0) for o in objs}
    base = certain(objs, [], **est)
    close = np.array(base.probs[Relation.CLOSE_TO], copy=True)
    close[2, 3] = close[3, 2] = 0.9
    belief = base.with_probs({**base.probs, Relation.CLOSE_TO: close})
    world = StackingWorld(objs, (On("a", "b"),), cfg)
    model = StackingPOMDP.of(world, belief)
    pushes = [a for a in model.policy.actions((-1,) * 4) if world.kind[a] == 3]
    assert pushes
    u = np.random.default_rng(1).random((500, STEP_DRAWS))
    for s in [(-1, -1, -1, -1), (-1, -1, -1, 0), (-1, -1, 3, -1), (2, -1, -1, -1)]:
        for a in pushes + list(world.looks):
            got = model.step_batch(s, a, u)
            for i, r in enumerate(u.tolist()):
                nxt, obs, rew, done = model.step(s, a, Draws(r))
                j = got.which[i]
                assert (got.states[j], got.obs[i].item(), got.rewards[j], got.done[j]) == (nxt, obs, rew, done)


def _both(make_agent, upper, **kw):
    out = []
    for cls in (ScalarDESPOT, DESPOT):
        planner = cls(upper, **kw)
        action = planner.plan(make_agent())
        out.append((action, planner))
    return out


def _assert_same_search(scalar, batched):
    (a0, p0), (a1, p1) = scalar, batched
    assert a1 == a0
    assert p1.last_num_sims == p0.last_num_sims
    assert p1.last_used_default == p0.last_used_default
    assert p1.root.lower == pytest.approx(p0.root.lower, abs=TOL)
    assert p1.root.upper == pytest.approx(p0.root.upper, abs=TOL)
    b0, b1 = p0.action_bounds(), p1.action_bounds()
    assert b1.keys() == b0.keys() and b0
    for a, (lo, hi) in b0.items():
        assert b1[a] == pytest.approx((lo, hi), abs=TOL), a


@pytest.mark.parametrize("p_left", [0.5, 0.85])
def test_batched_despot_equals_the_scalar_one_on_tiger(p_left):
    """Tiger has random rollouts and string observations: the generic ``step_batch``."""
    def upper(state, steps):
        return 10 * (1 - DISCOUNT**steps) / (1 - DISCOUNT)

    for seed in range(2):
        runs = _both(lambda: tiger_agent(p_left, seed=seed), upper, scenarios=200,  # noqa: B023
                     discount=DISCOUNT, max_depth=DEPTH, trials=60, seed=seed, pruning_constant=0.01)
        _assert_same_search(*runs)
        assert runs[1][1].last_nodes == runs[0][1].last_nodes


@pytest.mark.parametrize("n, seed", [(3, 0), (3, 1), (4, 2), (4, 3)])
def test_batched_despot_equals_the_scalar_one_on_stacking(n, seed):
    world, model, live = _stacking(n, seed)
    assert live

    def agent():
        return Agent(model, ParticleBelief([s for s, _ in live], [w for _, w in live]))

    runs = _both(agent, lambda s, k: world.upper_bound(s, k, 0.95), scenarios=100, trials=40, seed=seed)
    _assert_same_search(*runs)
