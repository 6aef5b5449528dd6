"""What the SAC agent observes and what it may do: the belief flattened, the action table.

Both the model environment (training) and the deployed policy build the observation
with :func:`flatten` from the same per-slot arrays, so the network sees one format
whatever produced the belief.

**Slots.** An episode's objects are laid into :data:`MAX_OBJECTS` slots: the goal's
objects first, in the order the goal names them, then the others in the episode's
order; unused slots are padded with zeros and marked absent. The order is a function of
the objects and the goal alone (known at ``reset``), and it puts "A", "B", "C" of every
task family in the same slots, which spares the network learning a permutation the
task gives away.

**Observation** (:data:`FEATURE_SIZE` numbers): the On, LeftOf, CloseTo and Touching
probabilities (slot x slot), Clear, the visibilities and the presence mask (per slot),
the goal as a slot x (table + slots) On matrix and a per-slot Clear flag, and the hand:
the held slot one-hot plus an "empty" flag (the runner's outcomes make the hand known,
as for ``nesy`` and ``pomcp``).

**Action table** (:data:`NUM_ACTIONS`, fixed across episodes): pick(slot); place(held,
target) with target the table or a slot (the held object is known, so place needs only
its target); look_closer(slot); push_obstacle(obstacle slot, target slot); stop. The
structure of the task masks it (:func:`valid_actions`): absent slots, placing with an
empty hand, picking, looking, pushing or stopping while holding, and pushes the stacking POMDP
would not consider (:class:`~nesy_maniskill.policies.pomdp.stacking_models.Sensing`:
the target occluded, the obstacle a free non-goal block close to it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import GroundAtom, ProbabilisticSymbolicState, Relation
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

N = MAX_OBJECTS
PAIR_RELATIONS = (Relation.ON, Relation.LEFT_OF, Relation.CLOSE_TO, Relation.TOUCHING)
EMPTY = -1
"""``held`` value of an empty hand."""
OCCLUDED_BELOW = 0.5
"""Visibility under which an object counts as occluded (``StackingModelConfig.occluded_below``)."""

PICK0 = 0
PLACE0 = PICK0 + N  # place(held, table), then place(held, slot j) at PLACE0 + 1 + j
LOOK0 = PLACE0 + N + 1
PUSH0 = LOOK0 + N  # push(o, x), o != x, at PUSH0 + o * (N - 1) + (x if x < o else x - 1)
STOP = PUSH0 + N * (N - 1)
NUM_ACTIONS = STOP + 1
FEATURE_SIZE = len(PAIR_RELATIONS) * N * N + 3 * N + N * (N + 1) + N + N + 1


def slot_order(objects: Sequence[str], goal: Sequence[GroundAtom]) -> tuple[str, ...]:
    """The episode's objects in slot order (see module doc); more than ``MAX_OBJECTS`` is an error."""
    if len(objects) > N:
        raise ValueError(f"SAC observes at most {N} objects (MAX_OBJECTS), got {len(objects)}")
    first: dict[str, None] = {}
    for atom in goal:
        for a in atom.args:
            if a != TABLE:
                if a not in objects:
                    raise ValueError(f"goal atom {atom} names {a!r}, not one of the objects {tuple(objects)}")
                first.setdefault(a, None)
    return tuple(first) + tuple(o for o in objects if o not in first)


@dataclass(frozen=True)
class Goal:
    """A goal in slot terms: ``below[i]`` the goal support of slot i (-1 table, -3 none), ``clear``."""

    below: np.ndarray  # (N,) int
    clear: np.ndarray  # (N,) bool

    @classmethod
    def of(cls, slots: Sequence[str], goal: Sequence[GroundAtom]) -> Goal:
        idx = {o: i for i, o in enumerate(slots)}
        below = np.full(N, -3, dtype=np.int64)
        clear = np.zeros(N, dtype=bool)
        for atom in goal:
            if atom.relation is Relation.ON:
                below[idx[atom.args[0]]] = -1 if atom.args[1] == TABLE else idx[atom.args[1]]
            elif atom.relation is Relation.CLEAR:
                clear[idx[atom.args[0]]] = True
            else:
                raise ValueError(f"SAC goals are On / Clear atoms, got {atom}")
        return cls(below, clear)


@dataclass(frozen=True)
class BeliefArrays:
    """A batch of beliefs in slot form: ``pairs`` (B, 4, N, N) in :data:`PAIR_RELATIONS` order,
    ``clear``, ``visibility`` (B, N) floats, ``present`` (B, N) bool."""

    pairs: np.ndarray
    clear: np.ndarray
    visibility: np.ndarray
    present: np.ndarray

    @classmethod
    def of(cls, belief: ProbabilisticSymbolicState, slots: Sequence[str]) -> BeliefArrays:
        """One perceived belief (batch of 1), reordered into ``slots`` and padded."""
        if set(belief.objects) != set(slots):
            raise ValueError(f"belief objects {belief.objects} differ from the episode's {tuple(slots)}")
        n = len(slots)
        perm = np.array([belief.index(o) for o in slots])
        pairs = np.zeros((1, len(PAIR_RELATIONS), N, N), dtype=np.float32)
        for r, rel in enumerate(PAIR_RELATIONS):
            pairs[0, r, :n, :n] = np.asarray(belief.probs[rel])[np.ix_(perm, perm)]
        clear = np.zeros((1, N), dtype=np.float32)
        clear[0, :n] = np.asarray(belief.probs[Relation.CLEAR])[perm]
        vis = np.zeros((1, N), dtype=np.float32)
        vis[0, :n] = [belief.estimates[o].visibility if o in belief.estimates else 1.0 for o in slots]
        present = np.zeros((1, N), dtype=bool)
        present[0, :n] = True
        return cls(pairs, clear, vis, present)


def flatten(b: BeliefArrays, goal_below: np.ndarray, goal_clear: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The (B, FEATURE_SIZE) float32 observation; ``goal_below`` / ``goal_clear`` (B, N), ``held`` (B,)."""
    batch = b.present.shape[0]
    rows = np.arange(batch)
    goal_on = np.zeros((batch, N, N + 1), dtype=np.float32)
    i, j = np.nonzero(goal_below >= -1)
    goal_on[i, j, goal_below[i, j] + 1] = 1.0
    hand = np.zeros((batch, N + 1), dtype=np.float32)
    hand[rows, np.where(held >= 0, held, N)] = 1.0
    return np.concatenate([
        b.pairs.reshape(batch, -1), b.clear, b.visibility, b.present.astype(np.float32),
        goal_on.reshape(batch, -1), goal_clear.astype(np.float32), hand,
    ], axis=1).astype(np.float32, copy=False)


def goal_objects(goal_below: np.ndarray, goal_clear: np.ndarray) -> np.ndarray:
    """(B, N) bool: the slots a goal names (moved, supporting or to be cleared)."""
    g = (goal_below >= -1) | goal_clear
    rows, cols = np.nonzero(goal_below >= 0)
    g[rows, goal_below[rows, cols]] = True
    return g


def push_index(o: int | np.ndarray, x: int | np.ndarray) -> int | np.ndarray:
    """The action index of push_obstacle(o, x) (o != x)."""
    return PUSH0 + o * (N - 1) + np.where(x < o, x, x - 1)


_PUSH_O, _PUSH_X = np.nonzero(~np.eye(N, dtype=bool))  # push k = PUSH0 + k, in push_index order


def valid_actions(b: BeliefArrays, goal_objects: np.ndarray, held: np.ndarray) -> np.ndarray:
    """(B, NUM_ACTIONS) bool: the actions the task's structure allows (see module doc);
    ``goal_objects`` (B, N) bool marks the slots the goal names."""
    batch = b.present.shape[0]
    mask = np.zeros((batch, NUM_ACTIONS), dtype=bool)
    empty = (held < 0)[:, None]
    present = b.present
    mask[:, PICK0:PICK0 + N] = present & empty
    mask[:, LOOK0:LOOK0 + N] = present & empty
    holding = ~empty
    mask[:, PLACE0] = holding[:, 0]
    not_held = np.ones((batch, N), dtype=bool)
    not_held[np.nonzero(held >= 0)[0], held[held >= 0]] = False
    mask[:, PLACE0 + 1:PLACE0 + 1 + N] = present & holding & not_held
    on = b.pairs[:, 0]
    # free: no On atom about it above 0.5 (an occluded neighbour's atoms read 0.5 and say nothing)
    free = (on.max(axis=1) <= 0.5) & (on.max(axis=2) <= 0.5) & present & ~goal_objects
    occluded = (b.visibility < OCCLUDED_BELOW) & present
    close = b.pairs[:, 2]
    o, x = _PUSH_O, _PUSH_X
    mask[:, PUSH0:STOP] = empty & free[:, o] & occluded[:, x] & (close[:, x, o] > 0.5)
    mask[:, STOP] = empty[:, 0]  # stopping while holding fails the task (it asks for an empty hand)
    return mask


def to_symbolic(action: int, slots: Sequence[str], held: str | None) -> SymbolicAction | None:
    """The project action of table entry ``action`` for an episode's ``slots`` (None: stop)."""
    if not 0 <= action < NUM_ACTIONS:
        raise ValueError(f"action {action} is outside the table of {NUM_ACTIONS}")
    if action == STOP:
        return None
    if action < PLACE0:
        return SymbolicAction(ActionKind.PICK, (slots[action - PICK0],))
    if action < LOOK0:
        if held is None:
            raise ValueError("place chosen with an empty hand (the mask forbids it)")
        k = action - PLACE0
        return SymbolicAction(ActionKind.PLACE, (held, TABLE if k == 0 else slots[k - 1]))
    if action < PUSH0:
        return SymbolicAction(ActionKind.LOOK_CLOSER, (slots[action - LOOK0],))
    k = action - PUSH0
    return SymbolicAction(ActionKind.PUSH_OBSTACLE, (slots[int(_PUSH_O[k])], slots[int(_PUSH_X[k])]))


def believed_goal(b: BeliefArrays, goal_below: np.ndarray, goal_clear: np.ndarray,
                  held: np.ndarray, stop_at: float) -> np.ndarray:
    """(B,) bool: the hand is empty and every goal atom's probability is at least ``stop_at``.

    The rule that ends an episode in training and in deployment alike (besides the
    network's own stop): the agent acts only while its belief does not already say done.
    """
    batch = b.present.shape[0]
    ok = held < 0
    i, j = np.nonzero(goal_below >= 0)
    p_on = np.ones((batch, N), dtype=np.float32)
    p_on[i, j] = b.pairs[i, 0, j, goal_below[i, j]]
    i, j = np.nonzero(goal_below == -1)  # On(x, table): x stands on no object
    p_on[i, j] = 1.0 - b.pairs[i, 0, j].max(axis=-1)
    p_clear = np.where(goal_clear, b.clear, 1.0)
    return ok & (p_on.min(axis=1) >= stop_at) & (p_clear.min(axis=1) >= stop_at)
