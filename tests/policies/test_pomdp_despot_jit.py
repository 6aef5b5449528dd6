"""The compiled stacking DESPOT against the Python one and the scalar oracle.

Two levels, as in ``test_pomdp_despot_batch``: the compiled stacking functions
(``stacking_jit``: goal test, actions needed, greedy action, one step) must give
exactly what :class:`StackingWorld` and :meth:`StackingPOMDP.step` give, on many random
configurations and random numbers; and the compiled search must take the scalar
search's action, run as many trials, and reach its bounds (to 1e-9: float sums in
another order), and the numpy-batched Python search's, on small stacking problems,
including ones where the tables start small and must grow mid-search.
"""

import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import test_pomdp_policy as pol
from scalar_despot import ScalarDESPOT
from test_pomdp_despot_batch import _assert_same_search, _stacking

from nesy_maniskill.jobs.bench.pomdp import blurred_belief
from nesy_maniskill.planning.random_problems import random_problem
from nesy_maniskill.policies.pomdp import (
    DESPOT,
    Agent,
    DESPOTPolicy,
    ParticleBelief,
    StackingModelConfig,
)
from nesy_maniskill.policies.pomdp.despot import STEP_DRAWS, _Root
from nesy_maniskill.policies.pomdp.despot_search import Search
from nesy_maniskill.policies.pomdp.framework import Draws
from nesy_maniskill.policies.pomdp.stacking_jit import (
    GOAL,
    GREEDY,
    NEEDED,
    config_key,
    intern,
    new_index,
    state_width,
    step,
    step_arrays,
    world_arrays,
)
from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
from nesy_maniskill.policies.pomdp.stacking_world import HELD, StackingUpperBound, StackingWorld
from nesy_maniskill.symbolic import ObjectEstimate, ProbabilisticSymbolicState

NOISY = StackingModelConfig(pick_fail=0.3, place_fail=0.3, push_fail=0.3,
                            on_false_positive=0.3, on_false_negative=0.3)


def _configs(world, live, rng, extra=60):
    """The particles' configurations and random walks from them (picks and places)."""
    out = {s for s, _ in live}
    frontier = list(out)
    for _ in range(extra):
        s = list(rng.choice(frontier))
        if HELD in s:
            x = s.index(HELD)
            free = [y for y in range(-1, world.n) if y != x and y not in s]
            s[x] = rng.choice(free)
        else:
            clear = [x for x in range(world.n) if x not in s]
            s[rng.choice(clear)] = HELD
        out.add(tuple(s))
        frontier.append(tuple(s))
    return sorted(out)


@pytest.mark.parametrize("n, seed", [(3, 0), (4, 1), (6, 2), (8, 3)])
def test_compiled_world_and_step_equal_the_python_ones(n, seed):
    world, model, live = _stacking(n, seed, NOISY)
    w = world_arrays(model)
    tab = np.empty((4096, state_width(n, 1)), dtype=np.int64)
    index, counts = new_index(len(tab)), np.zeros(2, dtype=np.int64)
    u = np.random.default_rng(seed).random((150, STEP_DRAWS))
    u3, sa = u[:, None, :].copy(), step_arrays(w)  # step reads u[d, k]: rows as depths
    kinds, checked = set(), 0
    for s in _configs(world, live, random.Random(seed)):
        sid = intern(w, tab, index, counts, np.array(s, dtype=np.int64), config_key(s))
        goal = world.goal_holds(s)
        assert bool(tab[sid, GOAL]) == goal
        if goal:
            continue
        assert tab[sid, NEEDED] == world.actions_needed(s)
        assert tab[sid, GREEDY] == world.greedy(s)
        for a in model.policy.actions(s):
            for i, row in enumerate(u):
                nxt, obs, r, done = step(*sa, tab, index, counts, sid, a, u3, i, 0)
                want = model.step(s, a, Draws(row.tolist()))
                got = (tuple(int(v) for v in tab[nxt, 5:5 + n]), int(obs), r, bool(done))
                assert got == want, (s, world.actions[a])
            kinds.add(world.kind[a])
            checked += 1
    assert counts[1] == 0 and kinds >= {0, 1, 2} and checked > 30


def _agent(model, live):
    return Agent(model, ParticleBelief([s for s, _ in live], [w for _, w in live]))


@pytest.mark.parametrize("n, seed", [(3, 0), (3, 1), (4, 2), (4, 3), (5, 4)])
def test_compiled_despot_equals_the_scalar_and_the_batched_one(n, seed):
    world, model, live = _stacking(n, seed)
    kw = {"scenarios": 100, "trials": 40, "seed": seed}
    runs = []
    for planner in (ScalarDESPOT(lambda s, k: world.upper_bound(s, k, 0.95), **kw),
                    DESPOT(lambda s, k: world.upper_bound(s, k, 0.95), **kw),  # the Python search
                    DESPOT(StackingUpperBound(world, 0.95), **kw)):  # the compiled one
        runs.append((planner.plan(_agent(model, live)), planner))
    assert isinstance(runs[2][1].root, _Root) and not isinstance(runs[1][1].root, _Root)
    _assert_same_search(runs[0], runs[2])
    _assert_same_search(runs[1], runs[2])
    assert runs[2][1].last_nodes == runs[0][1].last_nodes


def test_full_tables_grow_without_changing_the_search(monkeypatch):
    """Tiny tables: every table fills many times and each cut expansion is redone."""
    world, model, live = _stacking(5, 7)
    kw = {"scenarios": 120, "trials": 60, "seed": 3}
    big = DESPOT(StackingUpperBound(world, 0.95), **kw)
    a0 = big.plan(_agent(model, live))
    init = Search.__init__

    def tiny(self, *args):
        init(self, *args)
        self.states = self.states[:2].copy()
        self.alone = self.alone[:2].copy()
        self.tree = [a[:1].copy() for a in self.tree]

    monkeypatch.setattr(Search, "__init__", tiny)
    small = DESPOT(StackingUpperBound(world, 0.95), **kw)
    a1 = small.plan(_agent(model, live))
    assert (a1, small.last_num_sims, small.last_nodes) == (a0, big.last_num_sims, big.last_nodes)
    assert small.root.lower == big.root.lower and small.root.upper == big.root.upper
    assert small.action_bounds() == big.action_bounds()


def test_the_compiled_search_keeps_its_time_budget():
    world, model, live = _stacking(6, 5)
    planner = DESPOT(StackingUpperBound(world, 0.95), scenarios=500, time_budget_s=0.2, seed=0)
    planner.plan(_agent(model, live))
    assert planner.last_num_sims >= 1 and planner.last_planning_time < 1.0


def test_the_despot_policy_plans_with_the_compiled_search():
    policy = DESPOTPolicy(sims=5, time_budget_s=None, scenarios=50, seed=0)
    policy.reset(pol.OBJS, pol.GOAL, 0)
    d = policy.act(pol.certain([]))
    assert isinstance(policy.planner.root, _Root) and d.info["sims"] == 5 and d.action is not None


@pytest.mark.parametrize("n, seed", [(4, 6), (5, 8)])
def test_compiled_despot_leaves_out_unlocated_objects_as_the_python_one(n, seed):
    """One object has no estimate (the perception did not locate it): the policy model
    offers no action on it and its default policy waits where greedy would need it
    (Sensing.blocked); the compiled search must plan in that same model, as the scalar
    oracle does. (Not against the batched search here: the waiting default policy makes
    siblings of exactly equal bounds, which its sums in another order can tell apart; on
    (4, 6) it expands another node at trial 21 and answers otherwise at 40.)"""
    rng = random.Random(seed)
    prob = random_problem(rng, n, hold_prob=0.3)
    objs = prob.state.objects
    world = StackingWorld(objs, prob.goal)
    blurred = blurred_belief(prob.state, rng, blur=0.4, spurious=3)
    hidden = next(o for o in objs if o != prob.holding)
    est = {o: ObjectEstimate(o, (0.0, 0.1 * i, 0.03), (0.05,) * 3)
           for i, o in enumerate(objs) if o != hidden}
    belief = ProbabilisticSymbolicState(objs, blurred.probs, est)
    model = StackingPOMDP.of(world, belief, prob.holding)
    assert model.observation.sensing.blocked
    parts = world.particle_belief(belief, 300, np.random.default_rng(seed), prob.holding)
    live = [(s, w) for s, w in zip(parts.particles, parts.weights, strict=True) if not world.goal_holds(s)]
    kw = {"scenarios": 100, "trials": 40, "seed": seed}
    runs = [(p.plan(_agent(model, live)), p) for p in (
        ScalarDESPOT(lambda s, k: world.upper_bound(s, k, 0.95), **kw),
        DESPOT(StackingUpperBound(world, 0.95), **kw))]
    assert isinstance(runs[1][1].root, _Root)
    assert hidden not in world.actions[runs[1][0]].args
    _assert_same_search(runs[0], runs[1])
    assert runs[1][1].last_nodes == runs[0][1].last_nodes


def test_the_search_compiles_from_nothing(tmp_path):
    """warm_up in a fresh process with no numba cache compiles every search function: the
    ones that allocate keep NRT when the search's NRT-free ones call them (a warm cache had
    hidden that a first compile failed). In a fresh clone it fills the package's cache for
    the tests after it; where a cache exists, it compiles into an empty one instead."""
    from nesy_maniskill.policies.pomdp import despot_jit

    env = dict(os.environ)
    if any((Path(despot_jit.__file__).parent / "__pycache__").glob("*.nbi")):
        env["NUMBA_CACHE_DIR"] = str(tmp_path)
    code = "from nesy_maniskill.policies.pomdp.despot_search import warm_up; warm_up()"
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr[-2000:]
