"""The stacking POMDP's world: configurations, actions, the goal, and beliefs from perception.

One :class:`StackingWorld` per episode holds what every decision shares (the models of
one decision are in :mod:`.stacking_models`, built by :meth:`StackingPOMDP.of
<nesy_maniskill.policies.pomdp.stacking_models.StackingPOMDP.of>`).

**States** are stacking configurations: a tuple ``below`` with ``below[i]`` the index
of the object object ``i`` stands on, :data:`TABLE_ID` for the table, or
:data:`HELD` for the object in the gripper. Tuples hash and copy fast, and every
configuration built here is physically consistent (each object on one support, each
object carrying at most one, no cycles, at most one held).

**Actions** are small ints indexing :attr:`StackingWorld.actions` (the project's
:class:`SymbolicAction`\\ s): pick, place, look_closer and push_obstacle.

**Beliefs** come from the perception's On marginals: reading the On atoms of each
object as independent, conditioned on standing on at most one support, gives the
support distribution ``P(i on j) ~ odds(On(i, j))`` and ``P(i on table) ~ 1``. Supports
are sampled object by object in random order, each among the supports still
consistent (free, no cycle); the particle's importance weight is the product of the
normalisers, which makes the weighted particles a sample of the consistent
configurations with probability proportional to the product of those odds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.planning import goal_conflict, make_problem
from nesy_maniskill.policies.pomdp.framework import ParticleBelief
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import (
    GroundAtom,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.stacks import Stacks

TABLE_ID = -1
HELD = -2
Config = tuple[int, ...]

PICK, PLACE, LOOK, PUSH = range(4)
_KINDS = {ActionKind.PICK: PICK, ActionKind.PLACE: PLACE,
          ActionKind.LOOK_CLOSER: LOOK, ActionKind.PUSH_OBSTACLE: PUSH}


@dataclass(frozen=True)
class StackingModelConfig:
    """Numbers of the stacking POMDP (the ``model:`` block of the policies' YAMLs).

    Failure rates are guesses until the skills benchmark measures them; the On
    confusion rates can be measured with :func:`on_confusion_rates`.
    """

    pick_fail: float = 0.03
    place_fail: float = 0.03
    push_fail: float = 0.05
    on_false_positive: float = 0.15
    on_false_negative: float = 0.15
    closer_factor: float = 0.3
    occluded_below: float = 0.5
    goal_reward: float = 100.0
    step_cost: float = 1.0
    failure_penalty: float = 10.0

    def __post_init__(self) -> None:
        for f in ("pick_fail", "place_fail", "push_fail", "on_false_positive",
                  "on_false_negative", "occluded_below"):
            v = getattr(self, f)
            if not 0 <= v < 1:
                raise ValueError(f"{f} must lie in [0, 1), got {v}")
        if not 0 < self.closer_factor <= 1:
            raise ValueError(f"closer_factor must lie in (0, 1], got {self.closer_factor}")
        if self.goal_reward <= 0 or self.step_cost < 0 or self.failure_penalty < 0:
            raise ValueError("need goal_reward > 0, step_cost >= 0 and failure_penalty >= 0")


def on_confusion_rates(
    beliefs: Sequence[ProbabilisticSymbolicState], truths: Sequence[SymbolicState],
    threshold: float = 0.5,
) -> tuple[float, float]:
    """``(false positive, false negative)`` rates of On read at ``threshold``, from validation
    pairs (e.g. the calibration data), for ``on_false_positive`` / ``on_false_negative``."""
    p, y = paired_arrays(beliefs, truths, (Relation.ON,))[Relation.ON]
    if not y.any() or y.all():
        raise ValueError("need On atoms that hold and atoms that do not to measure confusion")
    said = p > threshold
    return float(np.mean(said[~y])), float(np.mean(~said[y]))


def _discounted_steps(k: int, discount: float) -> float:
    return float(k) if discount == 1 else (1 - discount**k) / (1 - discount)


class StackingWorld:
    """One episode's objects, goal and action table, with caches shared by all decisions.

    The goal test, the default policy (:meth:`greedy`) and the lower bound on remaining
    actions (:meth:`actions_needed`) depend on the configuration and goal only, so they
    are memoised per configuration for the whole episode (solvers ask millions of times
    about a few thousand configurations).
    """

    def __init__(
        self, objects: Sequence[str], goal: Sequence[GroundAtom],
        config: StackingModelConfig | None = None,
    ) -> None:
        self.objects = tuple(objects)
        self.config = config or StackingModelConfig()
        n = self.n = len(self.objects)
        if n < 1:
            raise ValueError("a stacking world needs at least one object")
        conflict = goal_conflict(make_problem(SymbolicState(self.objects, frozenset()), goal))
        if conflict is not None:
            raise ValueError(f"goal {list(map(str, goal))} cannot be reached: {conflict}")
        self.goal = tuple(goal)
        idx = {o: i for i, o in enumerate(self.objects)}
        self.goal_below: dict[int, int] = {}
        self.goal_clear: list[int] = []
        for atom in self.goal:
            if atom.relation is Relation.ON:
                self.goal_below[idx[atom.args[0]]] = (
                    TABLE_ID if atom.args[1] == TABLE else idx[atom.args[1]])
            else:
                self.goal_clear.append(idx[atom.args[0]])
        self._on_goals = tuple(self.goal_below.items())
        self._reserved = {y: x for x, y in self.goal_below.items() if y != TABLE_ID}

        acts: list[SymbolicAction] = []
        self.kind: list[int] = []
        self.arg0: list[int] = []
        self.arg1: list[int] = []

        def add(kind: ActionKind, a: int, b: int) -> None:
            names = [self.objects[a]] + ([] if b == -3 else [TABLE if b == TABLE_ID else self.objects[b]])
            acts.append(SymbolicAction(kind, tuple(names)))
            self.kind.append(_KINDS[kind])
            self.arg0.append(a)
            self.arg1.append(b)

        for x in range(n):
            add(ActionKind.PICK, x, -3)
        for x in range(n):
            for y in range(-1, n):
                if y != x:
                    add(ActionKind.PLACE, x, y)
        for x in range(n):
            add(ActionKind.LOOK_CLOSER, x, -3)
        for o in range(n):
            for x in range(n):
                if o != x:
                    add(ActionKind.PUSH_OBSTACLE, o, x)
        self.actions: tuple[SymbolicAction, ...] = tuple(acts)
        self.action_id = {a: i for i, a in enumerate(acts)}
        self.picks = tuple(range(n))
        self.looks = tuple(self.action_id[SymbolicAction(ActionKind.LOOK_CLOSER, (o,))]
                           for o in self.objects)
        self.places = tuple(
            tuple(i for i in range(len(acts)) if self.kind[i] == PLACE and self.arg0[i] == x)
            for x in range(n))
        self._greedy: dict[Config, int] = {}
        self._goal: dict[Config, bool] = {}
        self._needed: dict[Config, int] = {}
        # per object: the values a look may report for its support / its top (n each)
        self._support_values = [[TABLE_ID] + [j for j in range(n) if j != x] for x in range(n)]

    # ------------------------------------------------------------------ configurations
    def config_of(self, state: SymbolicState, holding: str | None = None) -> Config:
        """The configuration of a consistent certain state (objects without On on the table)."""
        idx = {o: i for i, o in enumerate(self.objects)}
        below = [TABLE_ID] * self.n
        for x, y in Stacks.of(state).below.items():
            below[idx[x]] = TABLE_ID if y == TABLE else idx[y]
        if holding is not None:
            below[idx[holding]] = HELD
        return tuple(below)

    def goal_holds(self, s: Config) -> bool:
        """The goal atoms hold and the hand is empty, as the env's success asks: picking
        the block that covers a Clear goal's object makes the atoms true, not the task."""
        g = self._goal.get(s)
        if g is None:
            g = self._goal[s] = HELD not in s and all(s[x] == y for x, y in self._on_goals) and all(
                x not in s and s[x] != HELD for x in self.goal_clear)
        return g

    def _well_placed(self, s: Config) -> list[bool]:
        """Whether each object already stands where the goal wants it, on a correct tower."""
        memo: dict[int, bool] = {}
        gb, reserved, clear = self.goal_below, self._reserved, self.goal_clear

        def wp(x: int) -> bool:
            if x in memo:
                return memo[x]
            b = s[x]
            want = gb.get(x)
            if b == HELD or (want is not None and b != want):
                ok = False
            elif b == TABLE_ID:
                ok = True
            else:
                ok = reserved.get(b, x) == x and b not in clear and wp(b)
            memo[x] = ok
            return ok

        return [wp(x) for x in range(self.n)]

    def greedy(self, s: Config) -> int:
        """The default policy: the classic blocks-world strategy, deterministic, memoised.

        Holding x: put it on its goal support if that is clear and correctly placed,
        else on the table. Hand empty: pick a clear misplaced block whose goal support
        is ready, else a clear misplaced block standing on another (to unstack it).
        It solves every consistent goal in at most twice the optimal number of actions.
        """
        a = self._greedy.get(s)
        if a is not None:
            return a
        wp = self._well_placed(s)

        def ready(y: int) -> bool:
            return y == TABLE_ID or (y not in s and wp[y])

        gb = self.goal_below
        if HELD in s:
            x = s.index(HELD)
            y = gb.get(x, TABLE_ID)
            target = y if ready(y) else TABLE_ID
            a = self.action_id[SymbolicAction(ActionKind.PLACE, (
                self.objects[x], TABLE if target == TABLE_ID else self.objects[target]))]
        else:
            clear_misplaced = [x for x in range(self.n) if not wp[x] and x not in s]
            first = next((x for x in clear_misplaced if x in gb and ready(gb[x])), None)
            if first is None:
                first = next((x for x in clear_misplaced if s[x] != TABLE_ID), None)
            if first is None:
                raise RuntimeError(f"greedy stacking policy found no move in {s} (goal holds?)")
            a = first
        self._greedy[s] = a
        return a

    def actions_needed(self, s: Config) -> int:
        """An admissible lower bound on the actions from ``s`` to the goal.

        Every block that must be picked (misplaced with an On goal, on a block that must
        be clear or is another's goal support, or above such a block) costs a pick and,
        except possibly the last, a place; a held block costs a place first.
        """
        h = self._needed.get(s)
        if h is not None:
            return h
        if self.goal_holds(s):
            h = 0
        else:
            must = {x for x, y in self._on_goals if s[x] != HELD and s[x] != y}
            for y in self.goal_clear:
                if y in s:
                    must.add(s.index(y))
            for y, x in self._reserved.items():
                if y in s and s.index(y) != x:
                    must.add(s.index(y))
            todo = list(must)
            while todo:
                x = todo.pop()
                if x in s:
                    top = s.index(x)
                    if top not in must:
                        must.add(top)
                        todo.append(top)
            h = 2 * len(must) - 1 + (HELD in s) if must else 1
        self._needed[s] = h
        return h

    def upper_bound(self, s: Config, steps_left: int, discount: float) -> float:
        """No policy earns more: reach the goal in :meth:`actions_needed` steps, none failing."""
        return self.bound_of_needed(self.actions_needed(s), steps_left, discount)

    def bound_of_needed(self, h: int, steps_left: int, discount: float) -> float:
        """:meth:`upper_bound` of a configuration that needs ``h`` actions."""
        cfg = self.config
        if h == 0:
            return 0.0
        if h > steps_left:
            return -cfg.step_cost * _discounted_steps(steps_left, discount)
        return -cfg.step_cost * _discounted_steps(h, discount) + discount ** (h - 1) * cfg.goal_reward

    # ------------------------------------------------------------------ beliefs
    def particle_belief(
        self, belief: ProbabilisticSymbolicState, n_particles: int, rng: np.random.Generator,
        holding: str | None = None, eps: float = 1e-6,
    ) -> ParticleBelief:
        """Weighted configurations sampled from ``belief``'s On marginals (see module doc)."""
        if tuple(belief.objects) != self.objects:
            raise ValueError(f"belief objects {belief.objects} differ from the episode's {self.objects}")
        if n_particles < 1:
            raise ValueError(f"need at least one particle, got {n_particles}")
        n, P = self.n, n_particles
        p = np.clip(np.asarray(belief.probs[Relation.ON], dtype=np.float64), eps, 1 - eps)
        odds = p / (1 - p)
        np.fill_diagonal(odds, 0.0)
        held = None if holding is None else self.objects.index(holding)
        if held is not None:
            odds[held, :] = 0.0
            odds[:, held] = 0.0
        rows = np.arange(P)
        order = np.argsort(rng.random((P, n)), axis=1)
        below = np.full((P, n), TABLE_ID, dtype=np.int64)
        occupied = np.zeros((P, n), dtype=bool)
        above = np.zeros((P, n, n), dtype=bool)  # above[p, a, b]: a stands (transitively) on b
        log_w = np.zeros(P)
        for t in range(n):
            i = order[:, t]
            w = odds[i].copy()
            w[occupied] = 0.0
            w[above[rows, :, i]] = 0.0  # j above i: i on j would close a cycle
            cum = np.cumsum(np.concatenate([np.ones((P, 1)), w], axis=1), axis=1)
            z = cum[:, -1]
            log_w += np.log(z)
            pick = (cum < (rng.random(P) * z)[:, None]).sum(axis=1)
            sup = np.minimum(pick, n) - 1
            below[rows, i] = sup
            on = np.nonzero(sup >= 0)[0]
            if on.size:
                ri, si = i[on], sup[on]
                occupied[on, si] = True
                lifted = above[on, :, ri]  # everything standing on i, and i itself
                lifted[np.arange(on.size), ri] = True
                under = above[on, si, :]  # j and everything j stands on
                under[np.arange(on.size), si] = True
                above[on] |= lifted[:, :, None] & under[:, None, :]
        if held is not None:
            below[:, held] = HELD
        weights = np.exp(log_w - log_w.max())
        return ParticleBelief([tuple(r) for r in below.tolist()], weights.tolist())


@dataclass(frozen=True)
class StackingUpperBound:
    """:meth:`StackingWorld.upper_bound` at one discount, as DESPOT's ``upper_bound(state,
    steps_left)``. It depends on the state only through :meth:`~StackingWorld.actions_needed`,
    so the compiled search reads it from :meth:`table`."""

    world: StackingWorld
    discount: float

    def __call__(self, s: Config, steps_left: int) -> float:
        return self.world.upper_bound(s, steps_left, self.discount)

    def table(self, max_steps: int) -> np.ndarray:
        """``[h, steps]``: the bound of a state needing ``h`` actions (0 to 2n + 1) with
        ``steps`` (0 to ``max_steps``) left."""
        w = self.world
        return np.array([[w.bound_of_needed(h, k, self.discount) for k in range(max_steps + 1)]
                         for h in range(2 * w.n + 2)])
