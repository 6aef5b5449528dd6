"""The pieces an online POMDP solver works with: models, a particle belief, an agent.

The split follows pomdp-py's: a problem is a :class:`TransitionModel`, an
:class:`ObservationModel`, a :class:`RewardModel` and a :class:`PolicyModel` (which
actions exist, and the default policy for rollouts), bundled in a :class:`POMDP`; an
:class:`Agent` owns the model and its current :class:`ParticleBelief`; a planner
(:class:`~nesy_maniskill.policies.pomdp.pomcp.POMCP`,
:class:`~nesy_maniskill.policies.pomdp.despot.DESPOT`) has ``plan(agent)`` and
``update(agent, action, observation)`` and reports simulations and time per decision.

States, actions and observations are any hashable values (the solvers group
histories by them). Randomness is drawn through an object with a ``random()`` method
(:class:`random.Random`, or DESPOT's per-scenario streams), and models may call only
that method: it is what lets DESPOT replay a scenario deterministically.
"""

from __future__ import annotations

import bisect
import contextlib
import gc
import itertools
import math
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable, Hashable, Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

State = Hashable
Action = Hashable
Observation = Hashable


class Uniform(Protocol):
    """A source of uniform numbers in [0, 1): all a model may ask of randomness."""

    def random(self) -> float: ...


class TransitionModel(ABC):
    @abstractmethod
    def sample(self, state: State, action: Action, rng: Uniform) -> State:
        """A next state drawn from T(. | state, action)."""


class ObservationModel(ABC):
    @abstractmethod
    def sample(self, next_state: State, action: Action, rng: Uniform) -> Observation:
        """An observation drawn from O(. | next_state, action)."""

    @abstractmethod
    def probability(self, observation: Observation, next_state: State, action: Action) -> float:
        """O(observation | next_state, action), used to reweight particles."""


class RewardModel(ABC):
    @abstractmethod
    def reward(self, state: State, action: Action, next_state: State) -> float:
        """The reward of the transition ``state -> next_state`` under ``action``."""

    def terminal(self, state: State) -> bool:
        """Whether the episode ends in ``state`` (no reward follows)."""
        return False


class PolicyModel(ABC):
    #: True when :meth:`rollout` draws no random numbers. DESPOT then knows that a group of
    #: scenarios in one state acts as each of them would alone, and memoises the default
    #: policy's value per scenario instead of re-simulating it for every node.
    deterministic_rollout: bool = False

    @abstractmethod
    def actions(self, state: State) -> Sequence[Action]:
        """The actions available at a history whose particles include ``state``.

        Solvers ask once per history node, with one of its particles, so the answer must
        depend only on what the history reveals (in stacking: what the hand holds).
        """

    @abstractmethod
    def rollout(self, state: State, rng: Uniform) -> Action:
        """The default policy's action in a (sampled, hence known) state."""

    def default_action(self, states: Sequence[State], rng: Uniform) -> Action:
        """A history-based default policy: the rollout action of the most common particle.

        DESPOT needs a policy of the *belief* for its lower bound (a rollout that reads
        each scenario's true state would not be a policy the agent can follow); acting as
        if the mode were true is the usual choice.
        """
        mode = Counter(states).most_common(1)[0][0]
        return self.rollout(mode, rng)


@dataclass(frozen=True)
class POMDP:
    """A problem as a generative model: the four parts and one ``step``."""

    transition: TransitionModel
    observation: ObservationModel
    reward: RewardModel
    policy: PolicyModel

    def step(
        self, state: State, action: Action, rng: Uniform
    ) -> tuple[State, Observation, float, bool]:
        """``(next_state, observation, reward, terminal)`` of one simulated step."""
        nxt = self.transition.sample(state, action, rng)
        obs = self.observation.sample(nxt, action, rng)
        return nxt, obs, self.reward.reward(state, action, nxt), self.reward.terminal(nxt)

    def step_unobserved(
        self, state: State, action: Action, rng: Uniform
    ) -> tuple[State, float, bool]:
        """``step`` without the observation, for rollouts (nothing branches on it)."""
        nxt = self.transition.sample(state, action, rng)
        return nxt, self.reward.reward(state, action, nxt), self.reward.terminal(nxt)


class ParticleBelief:
    """A belief as weighted particles (weights normalised; equal when not given)."""

    def __init__(self, particles: Sequence[State], weights: Sequence[float] | None = None) -> None:
        if not particles:
            raise ValueError("a particle belief needs at least one particle")
        self.particles = list(particles)
        if weights is None:
            self.weights = [1.0 / len(self.particles)] * len(self.particles)
        else:
            if len(weights) != len(self.particles):
                raise ValueError(f"got {len(weights)} weights for {len(self.particles)} particles")
            total = math.fsum(weights)
            if not total > 0 or any(w < 0 for w in weights):
                raise ValueError("particle weights must be non-negative with a positive sum")
            self.weights = [w / total for w in weights]
        self._cum = list(itertools.accumulate(self.weights))

    @classmethod
    def from_distribution(
        cls, probs: dict[State, float], n: int, rng: Uniform
    ) -> ParticleBelief:
        """``n`` unweighted particles drawn from an explicit distribution."""
        states, weights = list(probs), list(probs.values())
        return cls(ParticleBelief(states, weights).draw(n, rng))

    def __len__(self) -> int:
        return len(self.particles)

    def sample(self, rng: Uniform) -> State:
        i = bisect.bisect_right(self._cum, rng.random() * self._cum[-1])
        return self.particles[min(i, len(self.particles) - 1)]

    def draw(self, n: int, rng: Uniform) -> list[State]:
        """``n`` particles resampled by weight."""
        return [self.sample(rng) for _ in range(n)]

    def probability(self, event: Callable[[State], bool]) -> float:
        """The belief's probability of ``event`` (a predicate on states)."""
        return math.fsum(w for s, w in zip(self.particles, self.weights, strict=True) if event(s))

    def histogram(self) -> dict[State, float]:
        out: dict[State, float] = {}
        for s, w in zip(self.particles, self.weights, strict=True):
            out[s] = out.get(s, 0.0) + w
        return out

    def update(
        self, model: POMDP, action: Action, observation: Observation, rng: Uniform, n: int | None = None
    ) -> ParticleBelief:
        """The posterior after ``action`` and ``observation`` (a bootstrap particle filter).

        Every particle moves through the transition model and is weighted by the
        observation's likelihood; the result is resampled to ``n`` (default: as many as
        now) equal-weight particles. Raises ``ValueError`` when no particle explains the
        observation (particle deprivation that no reweighting can repair).
        """
        moved = [model.transition.sample(s, action, rng) for s in self.draw(len(self), rng)]
        weights = [model.observation.probability(observation, s, action) for s in moved]
        if not math.fsum(weights) > 0:
            raise ValueError(
                f"particle deprivation: none of {len(moved)} particles explains observation "
                f"{observation!r} after action {action!r}"
            )
        return ParticleBelief(ParticleBelief(moved, weights).draw(n or len(self), rng))


class Agent:
    """The decision maker: its model of the problem, its belief and its history."""

    def __init__(self, model: POMDP, belief: ParticleBelief) -> None:
        self.model = model
        self.belief = belief
        self.history: list[tuple[Action, Observation]] = []

    def set_belief(self, belief: ParticleBelief) -> None:
        """Replace the belief (e.g. from new perception); planners drop their search trees."""
        self.belief = belief

    def record(self, action: Action, observation: Observation) -> None:
        self.history.append((action, observation))


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector during a search.

    A search allocates hundreds of thousands of small tree nodes that all stay alive
    until it ends, and every allocation burst triggers a collection that walks them
    again: measured on the stacking POMDP, collections took two thirds of POMCP's time.
    Nothing a search allocates needs the cycle collector before it ends.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
