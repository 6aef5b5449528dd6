"""The Python side of the compiled DESPOT (:mod:`.despot_jit`): its tables and warm-up.

:class:`Search` owns one decision's tables (states, default values, nodes, branches,
scenario pool) and runs :func:`~.despot_jit.run` until it is done, doubling whichever
table it reports full; :func:`warm_up` compiles or loads the compiled functions once per
process, outside any decision's budget.
"""

from __future__ import annotations

import functools

import numpy as np

from nesy_maniskill.policies.pomdp.despot_default import (
    N_COUNTS,
    N_NODES,
    N_STEPS,
    NODES_FULL,
    POOL_FULL,
    SLOTS_FULL,
    TRIALS,
)
from nesy_maniskill.policies.pomdp.despot_jit import FULL, LOWER, UPPER, answer, run, start
from nesy_maniskill.policies.pomdp.stacking_jit import (
    N_STATES,
    OVERFLOW,
    STATES_FULL,
    new_index,
    reindex,
    state_width,
    step_arrays,
)


class Search:
    """One decision's compiled search: the tables, grown as :func:`run` asks."""

    def __init__(self, w: tuple, u: np.ndarray, scale: np.ndarray, ub: np.ndarray, xi: float,
                 lam: float, n: int) -> None:
        self.w, self.u, self.scale, self.ub, self.xi, self.lam, self.n = w, u, scale, ub, xi, lam, n
        self.depth, self.k = u.shape[0], u.shape[1]
        # first sizes near a 100-trial search's at 10 objects (K = 500): each table found full
        # undoes and redoes an expansion; np.empty commits no memory until it is written
        self.states = np.empty((4096, state_width(n, self.depth)), dtype=np.int64)
        self.alone = np.empty((4096, self.k))
        self.tree = [np.empty((1 << 16, 9), dtype=np.int64), np.empty((1 << 16, 5)),
                     np.empty((1 << 13, 3), dtype=np.int64), np.empty((1 << 13, 2)),
                     np.empty((1 << 17, 2), dtype=np.int64)]
        self.counts = np.zeros(N_COUNTS, dtype=np.int64)
        self.index = new_index(self.states.shape[0])
        # despot_jit's scratch buffers (SCRATCH): made once, not per compiled call; the fourth
        # of split's maps an observation + 1 ((n + 1) ** 2 + 1 of them) to its group
        self.scratch = tuple(np.full((n + 1) ** 2 + 1 if i == 11 else self.k + 1, -1, dtype=np.int64)
                             for i in range(18))
        # despot_default.group_value's memo (MEMO): index, entries, values, key pool, counts;
        # when it is full, groups are computed and not kept (values do not change)
        self.memo = (np.full(1 << 17, -1, dtype=np.int64), np.empty((1 << 16, 4), dtype=np.int64),
                     np.empty(1 << 16), np.empty(8192 * self.k, dtype=np.int64),
                     np.zeros(2, dtype=np.int64))

    def _c(self) -> tuple:
        return (self.w, self.states, self.index, self.counts, self.alone, self.u, self.scale,
                self.ub, self.depth, self.k, self.xi, self.lam,
                np.empty(self.depth + 1, dtype=np.int64), np.empty(self.depth + 1)
                ) + step_arrays(self.w) + self.scratch + self.memo

    def _grow(self) -> None:
        """Double the tables that were full."""
        def double(a: np.ndarray) -> np.ndarray:
            bigger = np.empty((2 * a.shape[0],) + a.shape[1:], dtype=a.dtype)
            bigger[:a.shape[0]] = a
            return bigger

        full = int(self.counts[OVERFLOW])
        if full & STATES_FULL:
            self.states = double(self.states)
            self.index = new_index(self.states.shape[0])
            reindex(self.states, self.counts[N_STATES], self.index)
        if full & SLOTS_FULL:
            self.alone = double(self.alone)
        for i, bit in enumerate((NODES_FULL, NODES_FULL, NODES_FULL, NODES_FULL, POOL_FULL)):
            if full & bit:
                self.tree[i] = double(self.tree[i])
        self.counts[OVERFLOW] = 0

    def run(self, root_cfgs: np.ndarray, root_ids: np.ndarray, max_trials: int, deadline: float,
            tol: float) -> tuple:
        """(action, used default, trials, nodes, steps, root lower, root upper, root actions,
        their lower and upper bounds)."""
        pool = self.tree[4]
        if pool.shape[0] < len(root_ids):
            self.tree[4] = np.empty((2 * len(root_ids), 2), dtype=np.int64)
        while True:
            sts = start(self._c(), tuple(self.tree), root_cfgs, root_ids)
            if not self.counts[OVERFLOW]:
                break
            self._grow()
            self.counts[:] = 0
            self.index = new_index(self.states.shape[0])
            self.memo[0][:], self.memo[4][:] = -1, 0  # state ids are made afresh
        while run(self._c(), tuple(self.tree), max_trials, deadline, tol) == FULL:
            self._grow()
        c, t = self._c(), tuple(self.tree)
        action, used, acts, lows, ups = answer(c, t, sts)
        nf = self.tree[1]
        return (int(action), bool(used), int(self.counts[TRIALS]), int(self.counts[N_NODES]),
                int(self.counts[N_STEPS]), float(nf[0, LOWER]), float(nf[0, UPPER]), acts, lows, ups)


@functools.cache
def warm_up() -> None:
    """Compile (first run, tens of seconds to minutes) or load from the on-disk cache (about
    a second) every compiled function, by planning once on a two-object problem, so that
    no decision pays for it."""
    from nesy_maniskill.policies.pomdp.despot import DESPOT
    from nesy_maniskill.policies.pomdp.framework import Agent, ParticleBelief
    from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
    from nesy_maniskill.policies.pomdp.stacking_world import StackingUpperBound, StackingWorld
    from nesy_maniskill.symbolic.atoms import On, ProbabilisticSymbolicState, SymbolicState

    state = SymbolicState(("a", "b"), frozenset())
    world = StackingWorld(state.objects, (On("a", "b"),))
    model = StackingPOMDP.of(world, ProbabilisticSymbolicState.from_state(state))
    planner = DESPOT(StackingUpperBound(world, 0.95), scenarios=4, trials=2, seed=0)
    planner.plan(Agent(model, ParticleBelief([world.config_of(state)])))
