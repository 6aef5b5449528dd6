"""The stacking POMDP's models for one decision: transition, observation, reward, policy.

They read the episode's :class:`~nesy_maniskill.policies.pomdp.stacking_world.StackingWorld`
(configurations, action table, goal) and, for the sensing, the decision's belief;
:meth:`StackingPOMDP.of` builds all four.

**Transitions.** pick(x) fails with ``pick_fail`` and always when something stands on
x (unsafe); place(x, y) fails with ``place_fail`` and always when y is not clear, and a
failed place leaves x in the hand (the skills abort before releasing). Information
actions change no configuration.

**Observations** are ints, kept few so that histories branch sensibly. pick and place
report their success flag (1 or 0), which also makes the hand state a function of the
history. look_closer(x) reports the translator's view of x's On atoms as one value,
``(support + 1) * (n + 1) + (top + 1)``: what x stands on (or the table) and what stands
on x (or nothing), each wrong with the On confusion rate of the truth (false negative
when the truth is an On atom, false positive when it is "none"), errors uniform over
the other values. A closer look scales both rates by ``closer_factor``, but not for an
occluded object (visibility below ``occluded_below``): the camera cannot see through
the occluder. push_obstacle(o, x) fails (-1) with ``push_fail`` and always when o is
not a free block on the table; otherwise x is in plain view and reported like a closer
look.

**Rewards**: ``-step_cost`` per action, ``-failure_penalty`` when pick or place fails
or a push is unsafe, ``+goal_reward`` on reaching the goal, which is terminal. (A push
that merely fails at random reveals nothing and costs its step only: its failure
shows in the observation, not in the world state a reward model sees.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.policies.base import unlocated
from nesy_maniskill.policies.pomdp.framework import (
    POMDP,
    BatchStep,
    ObservationModel,
    PolicyModel,
    RewardModel,
    TransitionModel,
    Uniform,
)
from nesy_maniskill.policies.pomdp.stacking_world import (
    HELD,
    PICK,
    PLACE,
    PUSH,
    TABLE_ID,
    Config,
    StackingWorld,
)
from nesy_maniskill.symbolic.actions import ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, Relation

FAILED = -1  # the observation of a push that revealed nothing


@dataclass(frozen=True)
class Sensing:
    """What the current perception allows: per-object look noise and the possible pushes."""

    look_noise: tuple[tuple[float, float], ...]  # per object: (false positive, false negative)
    push_noise: tuple[float, float]
    pushes: tuple[int, ...]  # action ids of the push_obstacle actions worth considering
    blocked: frozenset[int] = frozenset()  # action ids on objects the perception did not locate

    @classmethod
    def of(cls, world: StackingWorld, belief: ProbabilisticSymbolicState,
           holding: str | None, refused: frozenset[SymbolicAction] = frozenset()) -> Sensing:
        """``refused``: actions the skills refused on the present estimates (blocked too)."""
        cfg = world.config
        base = (cfg.on_false_positive, cfg.on_false_negative)
        closer = (base[0] * cfg.closer_factor, base[1] * cfg.closer_factor)
        vis = [belief.estimates[o].visibility if o in belief.estimates else 1.0
               for o in world.objects]
        occluded = [v < cfg.occluded_below for v in vis]
        on = np.asarray(belief.probs[Relation.ON])
        close = np.asarray(belief.probs[Relation.CLOSE_TO])
        goal_objs = {x for a in world.goal for x in a.args}
        pushes = []
        for x in range(world.n):
            if not occluded[x]:
                continue
            for o in range(world.n):
                name = world.objects[o]
                free = on[:, o].max(initial=0) < 0.5 and on[o].max(initial=0) < 0.5
                if (o != x and free and close[x, o] > 0.5 and name not in goal_objs
                        and name != holding):
                    pushes.append(world.action_id[SymbolicAction(
                        ActionKind.PUSH_OBSTACLE, (name, world.objects[x]))])
        noise = tuple(base if occ else closer for occ in occluded)
        blocked = frozenset(i for i, a in enumerate(world.actions) if a in refused or unlocated(belief, a))
        return cls(noise, closer, tuple(p for p in pushes if p not in blocked), blocked)


class StackingTransition(TransitionModel):
    def __init__(self, world: StackingWorld) -> None:
        self.w = world
        self.kind, self.arg0, self.arg1 = world.kind, world.arg0, world.arg1
        self.pick_fail, self.place_fail = world.config.pick_fail, world.config.place_fail

    def sample(self, state: Config, action: int, rng: Uniform) -> Config:
        kind, x = self.kind[action], self.arg0[action]
        if kind == PICK:
            if x in state or rng.random() < self.pick_fail:
                return state
            return state[:x] + (HELD,) + state[x + 1:]
        if kind == PLACE:
            y = self.arg1[action]
            if (y >= 0 and y in state) or rng.random() < self.place_fail:
                return state
            return state[:x] + (y,) + state[x + 1:]
        return state


def _free_on_table(s: Config, o: int) -> bool:
    return s[o] == TABLE_ID and o not in s


class StackingObservation(ObservationModel):
    def __init__(self, world: StackingWorld, sensing: Sensing) -> None:
        self.w, self.sensing = world, sensing
        self.kind, self.arg0, self.arg1 = world.kind, world.arg0, world.arg1
        self.n = world.n
        self.push_fail = world.config.push_fail

    def _truth(self, s: Config, x: int) -> tuple[int, int]:
        return s[x], (s.index(x) if x in s else TABLE_ID)

    def _noisy(self, truth: int, x: int, noise: tuple[float, float], rng: Uniform) -> int:
        err = noise[1] if truth >= 0 else noise[0]
        if rng.random() >= err:
            return truth
        vals = self.w._support_values[x]  # the same n values serve for support and top
        k = vals.index(truth)
        m = int(rng.random() * (self.n - 1))
        return vals[m if m < k else m + 1]

    def _p_noisy(self, report: int, truth: int, x: int, noise: tuple[float, float]) -> float:
        if report == x or not TABLE_ID <= report < self.n:
            return 0.0  # not a value a look at x can report
        err = noise[1] if truth >= 0 else noise[0]
        return 1.0 - err if report == truth else err / (self.n - 1)

    def sample(self, next_state: Config, action: int, rng: Uniform) -> int:
        kind, x = self.kind[action], self.arg0[action]
        if kind == PICK:
            return int(next_state[x] == HELD)
        if kind == PLACE:
            return int(next_state[x] != HELD)
        if kind == PUSH:
            if not _free_on_table(next_state, x) or rng.random() < self.push_fail:
                return FAILED
            x, noise = self.arg1[action], self.sensing.push_noise
        else:
            noise = self.sensing.look_noise[x]
        if self.n == 1:
            return 0
        sup, top = self._truth(next_state, x)
        r_sup = self._noisy(sup, x, noise, rng)
        r_top = self._noisy(top, x, noise, rng)
        return (r_sup + 1) * (self.n + 1) + (r_top + 1)

    def sample_batch(self, state: Config, action: int, u: np.ndarray) -> np.ndarray:
        """:meth:`sample` of an information action for every row of uniforms ``u``.

        Row by row it draws what :meth:`sample` draws, in the same order: the push's
        failure draw (only when the obstacle is free), then per reported value one draw
        for "wrong?" and, when wrong, one for which wrong value; ``pos`` is each row's
        next unused number.
        """
        kind, x, rows = self.kind[action], self.arg0[action], len(u)
        failed = np.zeros(rows, dtype=bool)
        pos = np.zeros(rows, dtype=np.intp)
        if kind == PUSH:
            if not _free_on_table(state, x):
                return np.full(rows, FAILED, dtype=np.int32)
            failed = u[:, 0] < self.push_fail
            pos += 1
            x, noise = self.arg1[action], self.sensing.push_noise
        else:
            noise = self.sensing.look_noise[x]
        if self.n == 1:
            return np.where(failed, FAILED, 0).astype(np.int32)
        sup, top = self._truth(state, x)
        r_sup = self._noisy_batch(sup, x, noise, u, pos)
        r_top = self._noisy_batch(top, x, noise, u, pos)
        obs = (r_sup + 1) * (self.n + 1) + (r_top + 1)
        return np.where(failed, FAILED, obs).astype(np.int32)

    def _noisy_batch(self, truth: int, x: int, noise: tuple[float, float], u: np.ndarray,
                     pos: np.ndarray) -> np.ndarray:
        """:meth:`_noisy` per row; advances ``pos`` in place past the numbers each row used."""
        err = noise[1] if truth >= 0 else noise[0]
        rows = np.arange(len(u))
        wrong = u[rows, pos] < err
        pos += 1
        out = np.full(len(u), truth, dtype=np.int64)
        if wrong.any():
            vals = self.w._support_values[x]
            k = vals.index(truth)
            m = (u[rows[wrong], pos[wrong]] * (self.n - 1)).astype(np.int64)
            out[wrong] = np.asarray(vals)[np.where(m < k, m, m + 1)]
            pos[wrong] += 1
        return out

    def probability(self, observation: int, next_state: Config, action: int) -> float:
        kind, x = self.kind[action], self.arg0[action]
        if kind in (PICK, PLACE):
            return float(observation == self.sample(next_state, action, _NoDraws()))
        scale = 1.0
        if kind == PUSH:
            if not _free_on_table(next_state, x):
                return float(observation == FAILED)
            if observation == FAILED:
                return self.push_fail
            scale, x, noise = 1.0 - self.push_fail, self.arg1[action], self.sensing.push_noise
        else:
            noise = self.sensing.look_noise[x]
        if self.n == 1:
            return scale * float(observation == 0)
        if observation < 0:
            return 0.0
        r_sup, r_top = divmod(observation, self.n + 1)
        sup, top = self._truth(next_state, x)
        return (scale * self._p_noisy(r_sup - 1, sup, x, noise)
                * self._p_noisy(r_top - 1, top, x, noise))


class _NoDraws:
    """For observations that are deterministic: asking it for a number is a bug."""

    def random(self) -> float:
        raise RuntimeError("a deterministic observation drew a random number")


class StackingReward(RewardModel):
    def __init__(self, world: StackingWorld) -> None:
        self.w = world
        cfg = world.config
        self.kind, self.arg0 = world.kind, world.arg0
        self.step, self.penalty, self.goal = cfg.step_cost, cfg.failure_penalty, cfg.goal_reward
        self.goal_holds = world.goal_holds

    def reward(self, state: Config, action: int, next_state: Config) -> float:
        kind, x = self.kind[action], self.arg0[action]
        r = -self.step
        if kind == PICK:
            if next_state[x] != HELD:
                r -= self.penalty
        elif kind == PLACE:
            if next_state[x] == HELD:
                r -= self.penalty
        elif kind == PUSH and not _free_on_table(state, x):
            r -= self.penalty
        if self.goal_holds(next_state) and not self.goal_holds(state):
            r += self.goal
        return r

    def terminal(self, state: Config) -> bool:
        return self.goal_holds(state)


class StackingPolicy(PolicyModel):
    """Actions by hand state (history-determined); rollouts follow :meth:`StackingWorld.greedy`."""

    deterministic_rollout = True

    def __init__(self, world: StackingWorld, sensing: Sensing) -> None:
        self.w, self.blocked = world, sensing.blocked
        # where everything is blocked, nothing runnable is known: all stay (tried anyway)
        free = tuple(a for a in world.picks + world.looks if a not in sensing.blocked) + sensing.pushes
        self.empty_hand = free or world.picks + world.looks
        self.places = tuple(tuple(a for a in acts if a not in sensing.blocked) or acts for acts in world.places)

    def actions(self, state: Config) -> Sequence[int]:
        """The actions the skills can run: none on an object the perception did not locate
        (the model keeps the decision's located objects over its horizon)."""
        if HELD in state:
            return self.places[state.index(HELD)]
        return self.empty_hand

    def rollout(self, state: Config, rng: Uniform) -> int:
        """The greedy stacker's action, or, where that needs an unlocated object, the first
        runnable action (a look, which changes no configuration: the default policy waits)."""
        a = self.w.greedy(state)
        return a if a not in self.blocked else self.actions(state)[0]


@dataclass(frozen=True)
class StackingPOMDP(POMDP):
    """The four stacking models with :meth:`step` fused into one call.

    Solvers spend most of their time in ``step``; composing the models costs four calls
    and a goal test per step, so this computes the same next state, observation and
    reward (from the same random numbers, drawn in the same order) inline. Steps are
    taken from non-terminal states only, as both solvers do.
    """

    @classmethod
    def of(cls, world: StackingWorld, belief: ProbabilisticSymbolicState,
           holding: str | None = None, refused: frozenset[SymbolicAction] = frozenset()) -> StackingPOMDP:
        """The models for one decision: look noise and push options follow ``belief``; no
        action on an unlocated object, none of the ``refused`` ones."""
        sensing = Sensing.of(world, belief, holding, refused)
        return cls(StackingTransition(world), StackingObservation(world, sensing),
                   StackingReward(world), StackingPolicy(world, sensing))

    def __post_init__(self) -> None:
        w = self.transition.w  # type: ignore[attr-defined]
        cfg = w.config
        object.__setattr__(self, "_fast", (
            w.kind, w.arg0, w.arg1, cfg.pick_fail, cfg.place_fail, cfg.step_cost,
            cfg.step_cost + cfg.failure_penalty, cfg.goal_reward, w.goal_holds))

    def step(self, state: Config, action: int, rng: Uniform) -> tuple[Config, int, float, bool]:
        kind, arg0, arg1, pick_fail, place_fail, cost, fail_cost, goal, goal_holds = self._fast
        x = arg0[action]
        k = kind[action]
        if k == PICK:
            if x in state or rng.random() < pick_fail:
                return state, 0, -fail_cost, False
            nxt = state[:x] + (HELD,) + state[x + 1:]
        elif k == PLACE:
            y = arg1[action]
            if (y >= 0 and y in state) or rng.random() < place_fail:
                return state, 0, -fail_cost, False
            nxt = state[:x] + (y,) + state[x + 1:]
        else:  # information actions leave the configuration (non-terminal) as it is
            obs = self.observation.sample(state, action, rng)
            unsafe = k == PUSH and not _free_on_table(state, x)
            return state, obs, -fail_cost if unsafe else -cost, False
        if goal_holds(nxt):
            return nxt, 1, goal - cost, True
        return nxt, 1, -cost, False

    def step_batch(self, state: Config, action: int, u: np.ndarray) -> BatchStep:
        """:meth:`step` for every row of uniforms ``u``, vectorised (the same numbers, the same
        results: pick and place draw their failure from the first number only when they are
        safe; information actions draw as :meth:`StackingObservation.sample_batch`)."""
        kind, arg0, arg1, pick_fail, place_fail, cost, fail_cost, goal, goal_holds = self._fast
        x, k = arg0[action], kind[action]
        if k == PICK or k == PLACE:
            if k == PICK:
                blocked, p_fail, put = x in state, pick_fail, HELD
            else:
                put = arg1[action]
                blocked, p_fail = put >= 0 and put in state, place_fail
            if blocked:
                return BatchStep((state,), np.zeros(len(u), dtype=np.intp),
                                 np.zeros(len(u), dtype=np.int32), (-fail_cost,), (False,))
            ok = u[:, 0] >= p_fail
            nxt = state[:x] + (put,) + state[x + 1:]
            done = goal_holds(nxt)
            return BatchStep((state, nxt), ok.astype(np.intp), ok.astype(np.int32),
                             (-fail_cost, goal - cost if done else -cost), (False, done))
        obs = self.observation.sample_batch(state, action, u)  # type: ignore[attr-defined]
        unsafe = k == PUSH and not _free_on_table(state, x)
        return BatchStep((state,), np.zeros(len(u), dtype=np.intp), obs,
                         (-fail_cost if unsafe else -cost,), (False,))

    def step_unobserved(self, state: Config, action: int, rng: Uniform) -> tuple[Config, float, bool]:
        nxt, _, r, done = self.step(state, action, rng)
        return nxt, r, done
