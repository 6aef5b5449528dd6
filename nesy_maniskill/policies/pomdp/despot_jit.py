"""AR-DESPOT on the stacking POMDP, compiled with numba: :class:`~.despot.DESPOT`'s search.

The algorithm is :mod:`.despot`'s, step for step (trials along the highest upper bound
and the highest weighted excess uncertainty, ``PRUNE`` with lambda, backups, the
answer), with the same tie-breaking (the first best action in the model's order, the
first best child in order of its first scenario) and the same random numbers. What
changes is the storage: the tree lives in arrays, one row per belief node (depth,
parent, size, branches, observation, bounds) and per action branch (action, first
child, children, reward), a node's children in consecutive rows; the states in the
table of :mod:`.stacking_jit`.

A node's scenarios (ids ascending, each with its state id) are kept only for the
nodes the search expands: a leaf's are made again from its parent's when it is
expanded (stepping the parent's scenarios under the branch's action and keeping
those that saw the leaf's observation), so memory grows with expansions, not with
the ~90 children each one makes. The default policy's values (the lower bounds) come
from :mod:`.despot_default`, memoised per scenario alone and per multi-state group.

**Tables do not grow in compiled code** (a numba container that could hold a growing
array costs ~100 ns an access, more than a step). When one is full the expansion in
progress sets ``OVERFLOW``, finishes harmlessly, is undone, and :func:`run` returns
``FULL`` with the trial's place (``CUR``, ``CHANGED``); :class:`~.despot_search.Search`
doubles the tables and calls it again, which redoes that expansion: the search is the
one an unbounded table would give. The time budget is read through ``objmode``
(``time.perf_counter``) once per trial and before every expansion, except in the first
trial, which always runs to its end, as the Python search does. Compiled functions are
cached on disk (``cache=True``: numba's ``__pycache__`` next to this file, or
``NUMBA_CACHE_DIR``); :func:`~.despot_search.warm_up` compiles or loads them before the
first decision. Numba checks only a function's own file for changes: after editing
:mod:`.stacking_jit`, also touch this file and :mod:`.despot_default` (or delete the
``*.nbi``/``*.nbc`` files), or the cached search keeps the old step.

**Speed: reference counts.** Compiled with numba's defaults, this search spent ~90 % of
its time in ``NRT_incref`` / ``NRT_decref`` (``gdb`` on a running search; the two
addresses ``perf`` found): every array a function receives, reads out of a tuple, or
slices is counted atomically, and an inlined :func:`~.stacking_jit.step` had its ~15
array arguments counted at every scenario step. Measured per part before the fixes, a
step cost 500-870 ns (the world tuple passed in: ~130 ns; a ``u[d, k]`` view: ~75 ns;
the successor call: ~150 ns) against ~9 ns inlined and uncounted. So the hot functions
allocate nothing (scratch buffers made once by :class:`~.despot_search.Search`, an
observation -> group map instead of a search) and compile with ``_nrt=False`` (numba
emits no reference counts there; it refuses anything that would need them), the step
is inlined and reads its successor memo before any call, and no tuple or view is
passed per scenario.

**Status (issue 19).** Back to back on CPU time (``time.process_time``, K = 500,
100-trial decisions, bench.py's first three problems per size, with a lead's
evaluation running on both cores; three runs), trials per CPU-second, compiled vs the
numpy-batched search: 1650-1760 vs 155-156 at 3 objects (~11x), 758-774 vs 38-40 at 5
(~19x), 350-415 vs 10-11 at 10 (33-38x; 343-521 per problem); every decision had the
same action, trials and root bounds (the node count differed on two of the nine
problems, e.g. 29337 vs 29628, presumably near-ties broken apart by sums in another
order). Against the issue's 3.5 trials/s at 10 objects that is 100-119x.
What bounds it now: half the time goes to the default policy's rollouts of groups in
several states (~4.6 M of the 6.3 M scenario steps of the first problem at 10
objects; memoising every depth's groups, not only the node's, cut all steps to 4.6 M
but cost more in hashing and key copies than it saved), ~12 % each to the expansions'
splits and the new nodes' bounds.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit, objmode

from nesy_maniskill.policies.pomdp.despot_default import (
    CHANGED,
    CUR,
    N_BRANCHES,
    N_NODES,
    N_POOL,
    N_STEPS,
    NODES_FULL,
    POOL_FULL,
    TRIALS,
    group_value,
    mode,
    split,
)
from nesy_maniskill.policies.pomdp.stacking_jit import (
    GOAL,
    HELD_OBJ,
    NEEDED,
    OVERFLOW,
    intern,
    rollout,
    step,
)

# node int columns / float columns; branch int columns / float columns
DEPTH, PARENT, SIZE, FIRST_BR, N_BR, PRUNED, OBS, BRANCH, POOL = range(9)
LOWER, UPPER, UPPER_RAW, DEFAULT, DEFAULT_RAW = range(5)
ACT, FIRST_CHILD, N_CHILD = range(3)
REWARD, RAW = range(2)
DONE, FULL = 0, 1  # what run() returns


@njit(cache=True)
def _now():
    with objmode(t="float64"):
        t = time.perf_counter()
    return t


@njit(cache=True, _nrt=False)
def _set_bounds(c, t, node, ids, sts, lo, hi, d):
    """A new node's default value and bounds (DESPOT._new_node)."""
    depth, lam, ub, nf, st = c[8], c[11], c[7], t[1], c[1]
    steps = depth - d
    raw = up = 0.0
    if steps > 0:
        raw = group_value(c, ids, sts, lo, hi, d)
        for i in range(lo, hi):
            up += ub[st[sts[i], NEEDED], steps]
        up = c[6][d] * up
    nf[node, DEFAULT_RAW], nf[node, DEFAULT] = raw, raw - lam
    nf[node, LOWER] = raw - lam
    nf[node, UPPER_RAW] = max(up, raw)
    nf[node, UPPER] = max(up - lam, raw - lam)


@njit(cache=True, _nrt=False)
def _scenarios(c, t, b, ids, sts):
    """Node ``b``'s scenario ids and states into ``ids`` and ``sts``, made from its (expanded)
    parent's on first use; returns how many (0, OVERFLOW set, when the pool is full)."""
    ni, pool, counts = t[0], t[4], c[3]
    if ni[b, POOL] < 0:
        p, m = ni[b, PARENT], ni[b, SIZE]
        start = counts[N_POOL]
        if start + m > pool.shape[0]:
            counts[OVERFLOW] |= POOL_FULL
            return 0
        a, kept, d = t[2][ni[b, BRANCH], ACT], 0, ni[p, DEPTH]
        kind, arg0, arg1, succ_col, pw, noise, push_noise, pr, gb, clear, reserved, places = c[14:26]
        st, index, u = c[1], c[2], c[5]
        counts[N_STEPS] += ni[p, SIZE]
        for i in range(ni[p, POOL], ni[p, POOL] + ni[p, SIZE]):
            ns, o, _, done = step(kind, arg0, arg1, succ_col, pw, noise, push_noise, pr, gb, clear,
                                  reserved, places, st, index, counts, pool[i, 1], a, u, d,
                                  pool[i, 0])
            if not done and o == ni[b, OBS]:
                pool[start + kept, 0], pool[start + kept, 1] = pool[i, 0], ns
                kept += 1
        if kept != m:
            raise RuntimeError("a node's scenarios did not replay")
        ni[b, POOL] = start
        counts[N_POOL] = start + m
    s, m = ni[b, POOL], ni[b, SIZE]
    for i in range(m):
        ids[i], sts[i] = pool[s + i, 0], pool[s + i, 1]
    return m


@njit(cache=True, _nrt=False)
def _expand(c, t, b):
    """Expand leaf ``b``; when a table is full, undo it (OVERFLOW stays set for the caller)."""
    ids, sts = c[42], c[43]
    m = _scenarios(c, t, b, ids, sts)
    if c[3][OVERFLOW]:
        return
    w, counts = c[0], c[3]
    held = c[1][sts[0], HELD_OBJ]
    actions = w[13][held, :w[14][held]] if held >= 0 else w[8]  # StackingPolicy.actions
    na = len(actions)
    if na == 0:
        raise ValueError("the policy model offers no action in a node's state")
    ni, bi, bf = t[0], t[2], t[3]
    nodes, branches = counts[N_NODES], counts[N_BRANCHES]
    if nodes + na * m > ni.shape[0] or branches + na > bi.shape[0]:
        counts[OVERFLOW] |= NODES_FULL
        return
    d, scale, lam = ni[b, DEPTH], c[6][ni[b, DEPTH]], c[11]
    ni[b, FIRST_BR], ni[b, N_BR] = branches, na
    kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear, reserved, places = c[14:26]
    st, index, u = c[1], c[2], c[5]
    nxt, grp, count, group_of, sub_ids, sub_sts, obs, starts = c[34:42]
    for a in actions:
        br = counts[N_BRANCHES]
        counts[N_BRANCHES] = br + 1
        ng, total = split(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear,
                           reserved, places, st, index, counts, u, ids, sts, 0, m, a, d, sub_ids,
                           sub_sts, 0, obs, starts, nxt, grp, count, group_of)
        first = counts[N_NODES]
        counts[N_NODES] = first + ng
        bi[br, ACT], bi[br, FIRST_CHILD], bi[br, N_CHILD] = a, first, ng
        bf[br, REWARD], bf[br, RAW] = scale * total - lam, scale * total
        for g in range(ng):
            node, lo, hi = first + g, starts[g], starts[g + 1]
            ni[node, DEPTH], ni[node, PARENT], ni[node, SIZE] = d + 1, b, hi - lo
            ni[node, FIRST_BR], ni[node, N_BR], ni[node, PRUNED] = -1, 0, 0
            ni[node, OBS], ni[node, BRANCH], ni[node, POOL] = obs[g], br, -1
            _set_bounds(c, t, node, sub_ids, sub_sts, lo, hi, d + 1)
    if counts[OVERFLOW]:
        counts[N_NODES], counts[N_BRANCHES] = nodes, branches
        ni[b, FIRST_BR], ni[b, N_BR] = -1, 0


@njit(cache=True, inline="always")
def _branch_sum(t, br, col, base):
    """A branch's reward (``base`` column) plus its children's ``col`` (_Branch.lower etc.)."""
    nf, bi = t[1], t[2]
    s = 0.0
    for ch in range(bi[br, FIRST_CHILD], bi[br, FIRST_CHILD] + bi[br, N_CHILD]):
        s += nf[ch, col]
    return t[3][br, base] + s


@njit(cache=True, _nrt=False)
def _backup(t, b):
    ni, nf = t[0], t[1]
    node = b if ni[b, FIRST_BR] >= 0 else ni[b, PARENT]
    while node >= 0:
        if ni[node, FIRST_BR] >= 0:
            f, nb = ni[node, FIRST_BR], ni[node, N_BR]
            lo, up = _branch_sum(t, f, LOWER, REWARD), _branch_sum(t, f, UPPER, REWARD)
            upr = _branch_sum(t, f, UPPER_RAW, RAW)
            for br in range(f + 1, f + nb):
                lo = max(lo, _branch_sum(t, br, LOWER, REWARD))
                up = max(up, _branch_sum(t, br, UPPER, REWARD))
                upr = max(upr, _branch_sum(t, br, UPPER_RAW, RAW))
            nf[node, LOWER] = max(nf[node, DEFAULT], lo)
            nf[node, UPPER] = max(nf[node, DEFAULT], up)
            nf[node, UPPER_RAW] = max(nf[node, DEFAULT_RAW], upr)
        node = ni[node, PARENT]


@njit(cache=True, inline="always")
def _excess(c, t, b):
    nf = t[1]
    weight = t[0][b, SIZE] / c[9]
    return nf[b, UPPER] - nf[b, LOWER] - weight * c[10] * (nf[0, UPPER] - nf[0, LOWER])


@njit(cache=True, _nrt=False)
def _blocked(ni, nf, lam, x):
    y = ni[x, PARENT]
    while y >= 0:
        if nf[y, UPPER_RAW] - nf[y, DEFAULT_RAW] <= lam * (ni[x, DEPTH] - ni[y, DEPTH]):
            return True
        y = ni[y, PARENT]
    return False


@njit(cache=True, _nrt=False)
def _prune(c, t, b):
    if c[11] == 0:
        return False
    ni, nf = t[0], t[1]
    blocked, x = False, b
    while x >= 0 and _blocked(ni, nf, c[11], x):
        ni[x, FIRST_BR], ni[x, PRUNED] = -1, 1
        nf[x, LOWER] = nf[x, UPPER] = nf[x, DEFAULT]
        nf[x, UPPER_RAW] = nf[x, DEFAULT_RAW]
        _backup(t, x)
        blocked = True
        x = ni[x, PARENT]
    return blocked


@njit(cache=True, _nrt=False)
def _explore(c, t, b, changed, deadline):
    """One trial's descent from ``b``: (leaf, changed, cut short by a full table)."""
    ni, bi = t[0], t[2]
    while ni[b, DEPTH] < c[8] and not ni[b, PRUNED] and _excess(c, t, b) > 0:
        if _prune(c, t, b):
            return b, True, False
        if ni[b, FIRST_BR] < 0:
            if deadline < math.inf and _now() >= deadline:
                break
            _expand(c, t, b)
            if c[3][OVERFLOW]:
                return b, changed, True
            changed = True
        best, best_up = -1, -math.inf
        for br in range(ni[b, FIRST_BR], ni[b, FIRST_BR] + ni[b, N_BR]):
            up = _branch_sum(t, br, UPPER, REWARD)
            if best < 0 or up > best_up:
                best, best_up = br, up
        if bi[best, N_CHILD] == 0:
            break
        child, child_ex = -1, -math.inf
        for ch in range(bi[best, FIRST_CHILD], bi[best, FIRST_CHILD] + bi[best, N_CHILD]):
            ex = _excess(c, t, ch)
            if child < 0 or ex > child_ex:
                child, child_ex = ch, ex
        b = child
    return b, changed, False


@njit(cache=True)
def start(c, t, root_cfgs, root_ids):
    """Make the root from scenarios ``root_ids`` (ascending) in configurations ``root_cfgs``;
    returns its state ids (check OVERFLOW: then start again with larger tables)."""
    w, st, index, counts = c[0], c[1], c[2], c[3]
    m, n = root_cfgs.shape[0], root_cfgs.shape[1]
    sts = np.empty(m, dtype=np.int64)
    for i in range(m):
        key = 0
        for j in range(n - 1, -1, -1):
            key = key * (n + 2) + root_cfgs[i, j] + 2
        sts[i] = intern(w, st, index, counts, root_cfgs[i].copy(), key)
        if st[sts[i], GOAL]:
            raise ValueError("a root scenario is terminal")
    ni, pool = t[0], t[4]
    ni[0, DEPTH], ni[0, PARENT], ni[0, SIZE], ni[0, FIRST_BR], ni[0, N_BR] = 0, -1, m, -1, 0
    ni[0, PRUNED], ni[0, OBS], ni[0, BRANCH], ni[0, POOL] = 0, 0, -1, 0
    pool[:m, 0] = root_ids
    pool[:m, 1] = sts
    counts[N_POOL], counts[N_NODES], counts[CUR] = m, 1, -1
    _set_bounds(c, t, 0, root_ids, sts, 0, m, 0)
    return sts


@njit(cache=True)
def run(c, t, max_trials, deadline, tol):
    """Trials until the budget, the gap or a stuck walk ends them (DONE), or a table is full
    (FULL: grow the tables, clear OVERFLOW, call again to redo the cut expansion)."""
    counts, nf = c[3], t[1]
    while True:
        b = counts[CUR]
        changed = counts[CHANGED] == 1
        first = counts[TRIALS] == 0  # the first trial always runs to its end (DESPOT.plan)
        if b < 0:
            if not ((max_trials < 0 or counts[TRIALS] < max_trials)
                    and (first or deadline == math.inf or _now() < deadline)
                    and nf[0, UPPER] - nf[0, LOWER] > tol):
                return DONE
            b, changed = 0, False
        leaf, changed, cut = _explore(c, t, b, changed, math.inf if first else deadline)
        if cut:
            counts[CUR], counts[CHANGED] = leaf, changed
            return FULL
        counts[CUR] = -1
        counts[TRIALS] += 1
        if not changed:
            return DONE  # the excess-uncertainty walk is stuck: no trial can improve the tree
        _backup(t, leaf)


@njit(cache=True)
def answer(c, t, root_sts):
    """(action, used the default policy, root actions, their lower and upper bounds)."""
    ni, nf = t[0], t[1]
    f, nb = ni[0, FIRST_BR], ni[0, N_BR] if ni[0, FIRST_BR] >= 0 else 0
    acts = np.empty(nb, dtype=np.int64)
    lows, ups = np.empty(nb), np.empty(nb)
    best, best_lower = -1, -math.inf
    for i in range(nb):
        acts[i] = t[2][f + i, ACT]
        lows[i], ups[i] = _branch_sum(t, f + i, LOWER, REWARD), _branch_sum(t, f + i, UPPER, REWARD)
        if lows[i] > best_lower:
            best, best_lower = acts[i], lows[i]
    used_default = best < 0 or nf[0, DEFAULT] > best_lower
    if used_default:
        m = len(root_sts)
        w = c[0]
        best = rollout(c[1], w[15], w[13], w[8],
                       mode(root_sts, 0, m, np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)))
    return best, used_default, acts, lows, ups
