"""The default policy's value in the compiled DESPOT (:mod:`.despot_jit`), memoised.

The lower bound of a node is the value of the history-based default policy (greedy on
the mode state of the node's scenarios, :meth:`DESPOT._default_value`). Two memos make
it cheap, and neither changes a value:

- a scenario alone in a known state follows the draw-free greedy policy: its value per
  (state, depth) is kept in a ``slots x K`` table (NaN: not yet computed), filled lazily
  along the scenario's path (:func:`_alone`);
- a group of scenarios in several states (where the policy's action depends on the whole
  group) is kept by its depth, scenario ids and states in an open-addressing table
  (:func:`group_value`), as the batched search's ``_defaults`` keeps it; uninformative
  looks give many siblings the very same group. The key is stored and compared in full,
  so a hit is exact; when the table is full, further groups are computed, not kept.

All of this compiles without numba's reference counting (``_nrt=False``: nothing here
allocates): with it, the arrays a hot loop reads were counted atomically at every
scenario step, ~90 % of the search's time (``gdb`` showed it in ``NRT_incref``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from nesy_maniskill.policies.pomdp.stacking_jit import CFG, OVERFLOW, UNKNOWN, rollout, step

# counters after stacking_jit's N_STATES and OVERFLOW; CUR / CHANGED: a trial cut short
N_SLOTS, N_STEPS, N_NODES, N_BRANCHES, N_POOL, TRIALS, CUR, CHANGED, N_COUNTS = range(2, 11)
SLOTS_FULL, NODES_FULL, POOL_FULL = 2, 4, 8  # OVERFLOW bits, with stacking_jit's STATES_FULL
# the search tuple (despot_search.Search._c): 14 members, then step_arrays (14-25), then
# SCRATCH's 18 int64 buffers (8 for _default_value, 4 for split, 6 for _expand), then MEMO's
# 5 arrays (group_value's index, entries, values, key pool, counts)
SCRATCH, MEMO = 26, 44
GROUP_HASH, GROUP_DEPTH, GROUP_SIZE, GROUP_KEY = range(4)  # columns of group_value's entries


@njit(cache=True, inline="always")
def _slot(st, counts, al, col0, sid, d):
    """The row of (state, depth) in the default-value table, made (all NaN) on first use; the
    table's last row is scratch, answered (with OVERFLOW set) when the table is full.
    ``col0``: the state table's first slot column."""
    s = st[sid, col0 + d]
    if s == UNKNOWN:
        s = counts[N_SLOTS]
        if s >= al.shape[0] - 1:
            counts[OVERFLOW] |= SLOTS_FULL
            return al.shape[0] - 1
        for k in range(al.shape[1]):
            al[s, k] = np.nan
        counts[N_SLOTS] = s + 1
        st[sid, col0 + d] = s
    return s


@njit(cache=True, inline="always", _nrt=False)
def _alone(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear, reserved, places,
           blocked, runnable, empty_hand, st, index, counts, al, u, scale, depth, path, path_r,
           sid, d, k):
    """Scenario ``k``'s weighted value of the greedy policy from state ``sid`` at depth ``d``
    (the arguments before ``st`` are :func:`~.stacking_jit.step_arrays`)."""
    col0 = CFG + 3 * len(pw)
    value, n_path = 0.0, 0
    while d < depth:
        slot = _slot(st, counts, al, col0, sid, d)
        known = al[slot, k]
        if not math.isnan(known):
            value = known
            break
        a = rollout(st, blocked, runnable, empty_hand, sid)
        if a < 0:
            raise RuntimeError("greedy stacking policy found no move")
        counts[N_STEPS] += 1
        nxt, _, r, done = step(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear,
                               reserved, places, st, index, counts, sid, a, u, d, k)
        path[n_path], path_r[n_path] = slot, scale[d] * r
        n_path += 1
        if done:
            break
        sid, d = nxt, d + 1
    for i in range(n_path - 1, -1, -1):
        value += path_r[i]
        if not counts[OVERFLOW]:  # a full table may have answered a wrong state on the way
            al[path[i], k] = value
    return value


@njit(cache=True, inline="always", _nrt=False)
def mode(sts, lo, hi, distinct, count):
    """The most common state of ``sts[lo:hi]`` (the first to occur among equally common
    ones); ``distinct`` and ``count`` are scratch."""
    nd = 0
    for i in range(lo, hi):
        j = 0
        while j < nd and distinct[j] != sts[i]:
            j += 1
        if j == nd:
            distinct[nd], count[nd] = sts[i], 0
            nd += 1
        count[j] += 1
    best = 0
    for j in range(1, nd):
        if count[j] > count[best]:
            best = j
    return distinct[best]


@njit(cache=True, _nrt=False)
def split(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear, reserved, places,
           st, index, counts, u, ids, sts, lo, hi, a, d, out_ids, out_sts, off, out_obs, starts,
           nxt, grp, count, group_of):
    """Step ``ids[lo:hi]`` (states ``sts[lo:hi]``) under ``a`` at depth ``d``; the non-terminal
    ones grouped by observation in order of first scenario go to ``out_ids``/``out_sts`` from
    ``off``, group ``g`` at ``off + starts[g]:off + starts[g + 1]`` with observation
    ``out_obs[g]``. Returns (groups, summed reward). ``nxt``, ``grp``, ``count`` are scratch
    (``hi - lo + 1`` long); ``group_of`` maps an observation (+ 1) to its group, all -1 on
    entry and on return. The arguments before ``st`` are :func:`~.stacking_jit.step_arrays`."""
    m = hi - lo
    total, ng = 0.0, 0
    counts[N_STEPS] += m
    count[0] = 0
    for i in range(m):
        ns, o, r, done = step(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear,
                              reserved, places, st, index, counts, sts[lo + i], a, u, d,
                              ids[lo + i])
        total += r
        nxt[i] = ns
        if done:
            grp[i] = -1
            continue
        g = group_of[o + 1]
        if g < 0:
            g = group_of[o + 1] = ng
            out_obs[ng] = o
            count[ng + 1] = 0
            ng += 1
        grp[i] = g
        count[g + 1] += 1
    for g in range(ng):
        group_of[out_obs[g] + 1] = -1
        count[g + 1] += count[g]
    for g in range(ng + 1):
        starts[g] = count[g]
    for i in range(m):
        g = grp[i]
        if g >= 0:
            j = off + count[g]
            out_ids[j], out_sts[j] = ids[lo + i], nxt[i]
            count[g] += 1
    return ng, total


@njit(cache=True, _nrt=False)
def _default_value(c, ids, sts, lo, hi, d):
    """The weighted value of the history-based default policy (greedy on the mode state) for
    the scenarios ``ids[lo:hi]`` in states ``sts[lo:hi]``.

    Breadth-first over depths, as the scalar search's ``_default_value``: the groups of
    one depth lie side by side in ``cur`` (bounds in ``cut``), a group in one state adds
    its scenarios' memoised values alone, any other acts on its mode state and splits by
    observation into the next depth's groups. (Iterative: numba's on-disk cache
    crashes on recursive functions, numba issue #6061.) The buffers are the search's
    scratch (:data:`SCRATCH`), not allocated per call."""
    kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear, reserved, places = c[14:26]
    st, index, counts, al, u, scale, depth, path, path_r = (c[1], c[2], c[3], c[4], c[5], c[6],
                                                            c[8], c[12], c[13])
    cur_ids, cur_sts, nxt_ids, nxt_sts, cut, nxt_cut, obs, starts = c[26:34]
    nxt, grp, count, group_of = c[34:38]
    w = c[0]
    blocked, runnable, empty_hand = w[15], w[13], w[8]
    m = hi - lo
    for i in range(m):  # loops, not slice copies: those need NRT (see _expand)
        cur_ids[i], cur_sts[i] = ids[lo + i], sts[lo + i]
    col0 = CFG + 3 * len(pw)
    cut[0], cut[1], ng = 0, m, 1
    total = 0.0
    while ng > 0 and d < depth:
        nn, off = 0, 0
        nxt_cut[0] = 0
        for g in range(ng):
            lo, hi = cut[g], cut[g + 1]
            s0, same = cur_sts[lo], True
            for i in range(lo + 1, hi):
                if cur_sts[i] != s0:
                    same = False
                    break
            if same:
                slot, alone = _slot(st, counts, al, col0, s0, d), 0.0
                for i in range(lo, hi):
                    v = al[slot, cur_ids[i]]
                    if math.isnan(v):
                        v = _alone(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear,
                                   reserved, places, blocked, runnable, empty_hand, st, index,
                                   counts, al, u, scale, depth, path, path_r, s0, d, cur_ids[i])
                    alone += v
                total += alone
                continue
            a = rollout(st, blocked, runnable, empty_hand, mode(cur_sts, lo, hi, nxt, grp))
            k, reward = split(kind, arg0, arg1, succ_col, pw, noise, push_noise, p, gb, clear,
                              reserved, places, st, index, counts, u, cur_ids, cur_sts, lo, hi, a,
                              d, nxt_ids, nxt_sts, off, obs, starts, nxt, grp, count, group_of)
            for j in range(k):
                nxt_cut[nn + j + 1] = off + starts[j + 1]
            total += scale[d] * reward
            nn += k
            off = nxt_cut[nn]
        cur_ids, nxt_ids = nxt_ids, cur_ids
        cur_sts, nxt_sts = nxt_sts, cur_sts
        cut, nxt_cut = nxt_cut, cut
        ng, d = nn, d + 1
    return total


@njit(cache=True, _nrt=False)
def group_value(c, ids, sts, lo, hi, d):
    """:func:`_default_value` of scenarios ``ids[lo:hi]`` (states ``sts[lo:hi]``) at depth
    ``d``, memoised per group when they are in more than one state."""
    s0, m = sts[lo], hi - lo
    multi = False
    for i in range(lo + 1, hi):
        if sts[i] != s0:
            multi = True
            break
    if not multi:
        return _default_value(c, ids, sts, lo, hi, d)
    index, ent, val, keys, used = c[44:49]  # MEMO (numba indexes a tuple by literals only)
    h = d * -7046029254386353131 + m
    for i in range(lo, hi):  # FNV-style over (id, state) pairs; int64 products wrap
        h = (h ^ ids[i]) * 1099511628211
        h = (h ^ sts[i]) * 1099511628211
    mask = len(index) - 1
    slot = (h >> 7) & mask
    while index[slot] >= 0:
        e = index[slot]
        if ent[e, GROUP_HASH] == h and ent[e, GROUP_DEPTH] == d and ent[e, GROUP_SIZE] == m:
            off, same = ent[e, GROUP_KEY], True
            for i in range(m):
                if keys[off + i] != ids[lo + i] or keys[off + m + i] != sts[lo + i]:
                    same = False
                    break
            if same:
                return val[e]
        slot = (slot + 1) & mask
    v = _default_value(c, ids, sts, lo, hi, d)
    e, off = used[0], used[1]
    # a full state table may have answered wrong states on the way: keep only clean values
    if not c[3][OVERFLOW] and e < ent.shape[0] and 2 * e < len(index) and off + 2 * m <= len(keys):
        ent[e, GROUP_HASH], ent[e, GROUP_DEPTH], ent[e, GROUP_SIZE], ent[e, GROUP_KEY] = h, d, m, off
        val[e] = v
        for i in range(m):
            keys[off + i], keys[off + m + i] = ids[lo + i], sts[lo + i]
        index[slot] = e
        used[0], used[1] = e + 1, off + 2 * m
    return v
