"""The stacking POMDP compiled with numba: state table, default policy, bound, one step.

The compiled DESPOT (:mod:`.despot_jit`) needs the stacking models at a few
nanoseconds a call, so this module restates them over int arrays. They are the same
functions as :class:`~.stacking_world.StackingWorld` (``goal_holds``, ``greedy``,
``actions_needed``) and :meth:`StackingPOMDP.step <.stacking_models.StackingPOMDP.step>`
(same random numbers, drawn in the same order, same results); the tests check them
against the Python ones on random configurations.

**States** live in a table (an int64 array): one row per configuration met, with its key
(the configuration as a base-``n + 2`` number, :func:`config_key`), its derived facts
(goal holds, actions needed, the greedy action, the held object), the configuration,
``top`` (what stands on each object, ``-1`` for nothing), the successor of each pick
(hand empty) or place (hand full), found on first use, and the slot of its memoised
default-policy values per depth (see :mod:`.despot_jit`). The table does not grow
here (numba's typed containers that could hold a growing array cost ~100 ns an
access): a full table sets ``counts[OVERFLOW]`` and :func:`intern` answers state 0,
a real state, so callers finish without harm, discard what they did, and the caller
in Python grows the table and does it again.

**The world** is the tuple :func:`world_arrays` makes from one decision's model, with its
policy model's runnable actions (none on an object the perception did not locate:
``Sensing.blocked``, which :func:`rollout` also follows); hot
code passes :func:`step` its arrays one by one (:func:`step_arrays`), never the tuple,
and :func:`step` is inlined into its callers (see :mod:`.despot_jit` on reference
counts).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
from nesy_maniskill.policies.pomdp.stacking_world import HELD, LOOK, PICK, PLACE, PUSH, TABLE_ID

MAX_OBJECTS = 15  # keys are base-(n + 2) int64 numbers: 17 ** 15 < 2 ** 63
NO_GOAL = -3  # goal_below / reserved of an object without one
FAILED = -1  # a push that revealed nothing (stacking_models.FAILED)
UNKNOWN = -1  # a successor or memo slot not computed yet

# columns of the state table; CFG starts the n-wide blocks cfg, top, successor, then D slots
KEY, GOAL, NEEDED, GREEDY, HELD_OBJ, CFG = range(6)
# counters shared with despot_jit: states in the table, and which tables were full (bits)
N_STATES, OVERFLOW = range(2)
STATES_FULL = 1


def world_arrays(model: StackingPOMDP) -> tuple:
    """The compiled functions' view of one decision's stacking model (see :func:`step`)."""
    w = model.transition.w  # type: ignore[attr-defined]
    n, cfg, sensing = w.n, w.config, model.observation.sensing  # type: ignore[attr-defined]
    if n > MAX_OBJECTS:
        raise ValueError(f"the compiled stacking model handles at most {MAX_OBJECTS} objects, got {n}")
    goal_below = np.full(n, NO_GOAL, dtype=np.int64)
    for x, y in w.goal_below.items():
        goal_below[x] = y
    clear = np.zeros(n, dtype=np.int64)
    clear[list(w.goal_clear)] = 1
    reserved = np.full(n, NO_GOAL, dtype=np.int64)
    for y, x in w._reserved.items():
        reserved[y] = x
    places = np.array(w.places, dtype=np.int64).reshape(n, n)
    # the successor column of each pick / place action: x for pick(x), y's place in places[x]
    succ_col = np.full(len(w.actions), -1, dtype=np.int64)
    succ_col[list(w.picks)] = np.arange(n)
    for x in range(n):
        succ_col[places[x]] = np.arange(n)
    ints = (np.array(w.kind, dtype=np.int64), np.array(w.arg0, dtype=np.int64),
            np.array(w.arg1, dtype=np.int64), goal_below, clear, reserved, places, succ_col,
            np.array(model.policy.empty_hand, dtype=np.int64),  # type: ignore[attr-defined]
            (n + 2) ** np.arange(n, dtype=np.int64))
    floats = (np.array(sensing.look_noise, dtype=np.float64).reshape(n, 2),
              np.array(sensing.push_noise, dtype=np.float64),
              np.array([cfg.pick_fail, cfg.place_fail, cfg.push_fail, cfg.step_cost,
                        cfg.step_cost + cfg.failure_penalty, cfg.goal_reward]))
    # the policy model's runnable places per held object (-1 padded), how many, and the
    # actions on objects the perception did not locate (StackingPolicy, Sensing.blocked)
    runnable = np.full((n, n), -1, dtype=np.int64)
    for x, acts in enumerate(model.policy.places):  # type: ignore[attr-defined]
        runnable[x, :len(acts)] = acts
    counts = np.array([len(acts) for acts in model.policy.places], dtype=np.int64)  # type: ignore[attr-defined]
    blocked = np.zeros(len(w.actions), dtype=np.int64)
    blocked[list(sensing.blocked)] = 1
    return ints + floats + (runnable, counts, blocked)


def config_key(s: tuple[int, ...]) -> int:
    """A configuration as one int: ``sum((s[i] + 2) * (n + 2) ** i)``."""
    base = len(s) + 2
    return sum((v + 2) * base**i for i, v in enumerate(s))


@njit(cache=True, inline="always")
def _well_placed(goal_below, clear, reserved, cfg, x):
    while True:
        b, want = cfg[x], goal_below[x]
        if b == HELD or (want != NO_GOAL and b != want):
            return False
        if b == TABLE_ID:
            return True
        r = reserved[b]
        if (r != NO_GOAL and r != x) or clear[b]:
            return False
        x = b


@njit(cache=True, inline="always")
def _goal_holds(goal_below, clear, cfg, top):
    for x in range(len(cfg)):
        if cfg[x] == HELD or (goal_below[x] != NO_GOAL and cfg[x] != goal_below[x]):
            return False
        if clear[x] and top[x] != -1:
            return False
    return True


@njit(cache=True)
def _greedy(goal_below, clear, reserved, places, cfg, top, held):
    """StackingWorld.greedy; -1 when it finds no move (only where the goal holds)."""
    n = len(cfg)
    wp = np.empty(n, dtype=np.bool_)
    for x in range(n):
        wp[x] = _well_placed(goal_below, clear, reserved, cfg, x)
    if held >= 0:
        y = goal_below[held]
        if y == NO_GOAL:
            y = TABLE_ID
        if not (y == TABLE_ID or (top[y] == -1 and wp[y])):
            y = TABLE_ID
        return places[held, y + 1 if y < held else y]
    for x in range(n):  # a clear misplaced block whose goal support is ready
        y = goal_below[x]
        if not wp[x] and top[x] == -1 and y != NO_GOAL and (
                y == TABLE_ID or (top[y] == -1 and wp[y])):
            return x
    for x in range(n):  # else a clear misplaced block standing on another
        if not wp[x] and top[x] == -1 and cfg[x] != TABLE_ID:
            return x
    return -1


@njit(cache=True)
def _needed(goal_below, clear, reserved, cfg, top, held):
    """StackingWorld.actions_needed for a configuration where the goal does not hold."""
    n = len(cfg)
    must = np.zeros(n, dtype=np.bool_)
    for x in range(n):
        if goal_below[x] != NO_GOAL and cfg[x] != HELD and cfg[x] != goal_below[x]:
            must[x] = True
        if clear[x] and top[x] != -1:
            must[top[x]] = True
        if reserved[x] != NO_GOAL and top[x] != -1 and top[x] != reserved[x]:
            must[top[x]] = True
    for x in range(n):  # and everything above a block that must move
        if must[x]:
            t = top[x]
            while t != -1 and not must[t]:
                must[t] = True
                t = top[t]
    count = must.sum()
    if count == 0:
        return 1
    return 2 * count - 1 + (1 if held >= 0 else 0)


def state_width(n: int, depth: int) -> int:
    """Columns of the state table for ``n`` objects and ``depth`` memo slots."""
    return CFG + 3 * n + depth


def new_index(rows: int) -> np.ndarray:
    """An empty key -> state id hash index for a table of ``rows`` states (an int64 array, not
    a numba typed dict: passing one of those to a compiled function costs ~150 ns a call)."""
    return np.full(1 << (2 * rows - 1).bit_length(), -1, dtype=np.int64)


@njit(cache=True, inline="always")
def _home(index, key):
    return ((key * -7046029254386353131) >> 17) & (len(index) - 1)  # Fibonacci hashing


@njit(cache=True)
def reindex(tab, count, index):
    """Fill the empty ``index`` with the table's first ``count`` states."""
    for sid in range(count):
        h = _home(index, tab[sid, KEY])
        while index[h] >= 0:
            h = (h + 1) & (len(index) - 1)
        index[h] = sid


@njit(cache=True)
def intern(w, tab, index, counts, cfg, key):
    """The id of configuration ``cfg`` (key ``key``), adding its row on first sight (or 0,
    with ``counts[OVERFLOW]`` set, when the table is full)."""
    return _intern(w[3], w[4], w[5], w[6], tab, index, counts, cfg, key)


# _nrt=True explicitly, here and in _successor: they allocate, and the search's NRT-free
# functions (despot_default) reach them through step; numba compiles a callee with its
# caller's flags unless the callee sets them, so without it a first compile (no cache)
# fails with "NRT required but not enabled"
@njit(cache=True, _nrt=True)
def _intern(goal_below, clear, reserved, places, tab, index, counts, cfg, key):
    h = _home(index, key)
    while index[h] >= 0:
        if tab[index[h], KEY] == key:
            return index[h]
        h = (h + 1) & (len(index) - 1)
    n, sid = len(cfg), counts[N_STATES]
    if sid >= tab.shape[0]:
        counts[OVERFLOW] |= STATES_FULL
        return 0
    row = tab[sid]
    row[CFG:CFG + n] = cfg
    top = row[CFG + n:CFG + 2 * n]
    top[:] = -1
    held = -1
    for i in range(n):
        if cfg[i] >= 0:
            if top[cfg[i]] == -1:
                top[cfg[i]] = i
        elif cfg[i] == HELD and held == -1:
            held = i
    row[CFG + 2 * n:] = UNKNOWN
    goal = _goal_holds(goal_below, clear, cfg, top)
    row[KEY], row[GOAL], row[HELD_OBJ] = key, goal, held
    row[NEEDED] = 0 if goal else _needed(goal_below, clear, reserved, cfg, top, held)
    row[GREEDY] = -1 if goal else _greedy(goal_below, clear, reserved, places, cfg, top, held)
    index[h] = sid
    counts[N_STATES] = sid + 1
    return sid


@njit(cache=True, _nrt=True)
def _successor(goal_below, clear, reserved, places, succ_col, pw, tab, index, counts, sid, a, x,
               value):
    """The state ``sid`` becomes when pick / place ``a`` sets object ``x``'s support to
    ``value``, found and noted in its successor column (:func:`step` reads that first)."""
    n = len(pw)
    col = CFG + 2 * n + succ_col[a]
    cfg = tab[sid, CFG:CFG + n].copy()
    key = tab[sid, KEY] + (value - cfg[x]) * pw[x]
    cfg[x] = value
    nxt = _intern(goal_below, clear, reserved, places, tab, index, counts, cfg, key)
    if not counts[OVERFLOW]:
        tab[sid, col] = nxt
    return nxt


@njit(cache=True, inline="always")
def _noisy(truth, x, n, err_fp, err_fn, u, d, s, pos):
    """StackingObservation._noisy: a reported support/top and the next unused number of
    ``u[d, s]`` (indexed in full: a view ``u[d, s]`` costs ~75 ns of reference counts)."""
    err = err_fn if truth >= 0 else err_fp
    if u[d, s, pos] >= err:
        return truth, pos + 1
    k = 0 if truth == TABLE_ID else (truth + 1 if truth < x else truth)  # its index in the values
    m = int(u[d, s, pos + 1] * (n - 1))
    i = m if m < k else m + 1
    return (TABLE_ID if i == 0 else (i - 1 if i - 1 < x else i)), pos + 2


@njit(cache=True, inline="always", _nrt=False)
def rollout(tab, blocked, runnable, empty_hand, sid):
    """StackingPolicy.rollout: the greedy action, or where that acts on an unlocated object
    (``blocked``) the first runnable one; the arrays are :func:`world_arrays`' 15, 13, 8."""
    a = tab[sid, GREEDY]
    if a >= 0 and blocked[a]:
        held = tab[sid, HELD_OBJ]
        a = runnable[held, 0] if held >= 0 else (empty_hand[0] if len(empty_hand) else -1)
        if a < 0:
            raise ValueError("the policy model offers no runnable action")
    return a


def step_arrays(w: tuple) -> tuple:
    """What :func:`step` takes of the world, in its order, as separate arrays: a tuple passed
    to a compiled function costs an atomic reference count per member and per call (~10 ns
    each: passing the whole world tuple made a step cost ~500 ns instead of ~10), so hot code
    passes only these."""
    return w[0], w[1], w[2], w[7], w[9], w[10], w[11], w[12], w[3], w[4], w[5], w[6]


@njit(cache=True, inline="always")
def step(kind, arg0, arg1, succ_col, pw, look_noise, push_noise, p, goal_below, clear, reserved,
         places, tab, index, counts, sid, a, u, d, k):
    """StackingPOMDP.step from state ``sid`` under action ``a`` with the uniforms ``u[d, k]``:
    ``(next state id, observation, reward, terminal)``. May add the next state. The
    arguments before ``tab`` are :func:`step_arrays`. Inlined into its callers (numba IR):
    a call boundary costs its array arguments' reference counts, ~60 ns, six times the step."""
    n = len(pw)
    kd, x = kind[a], arg0[a]
    top = CFG + n
    if kd == PICK or kd == PLACE:
        if kd == PICK:
            blocked, fail, value = tab[sid, top + x] != -1, p[0], HELD
        else:
            value = arg1[a]
            blocked, fail = value >= 0 and tab[sid, top + value] != -1, p[1]
        if blocked or u[d, k, 0] < fail:
            return sid, 0, -p[4], False
        nxt = tab[sid, CFG + 2 * n + succ_col[a]]
        if nxt == UNKNOWN:  # first use: a call (~150 ns of argument reference counts)
            nxt = _successor(goal_below, clear, reserved, places, succ_col, pw, tab, index, counts,
                             sid, a, x, value)
        if tab[nxt, GOAL]:
            return nxt, 1, p[5] - p[3], True
        return nxt, 1, -p[3], False
    pos = 0
    if kd == PUSH:
        if tab[sid, CFG + x] != TABLE_ID or tab[sid, top + x] != -1:  # not a free block on the table
            return sid, FAILED, -p[4], False
        if u[d, k, 0] < p[2]:
            return sid, FAILED, -p[3], False
        pos, x = 1, arg1[a]
        fp, fn = push_noise[0], push_noise[1]
    elif kd == LOOK:
        fp, fn = look_noise[x, 0], look_noise[x, 1]
    else:
        raise ValueError("unknown action kind")
    if n == 1:
        return sid, 0, -p[3], False
    r_sup, pos = _noisy(tab[sid, CFG + x], x, n, fp, fn, u, d, k, pos)
    r_top, pos = _noisy(tab[sid, top + x], x, n, fp, fn, u, d, k, pos)
    return sid, (r_sup + 1) * (n + 1) + (r_top + 1), -p[3], False
