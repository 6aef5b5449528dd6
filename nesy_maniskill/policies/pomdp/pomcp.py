"""POMCP (Silver & Veness, 2010): Monte-Carlo tree search over histories.

Each simulation draws a state from the root belief and descends the tree of
action-observation histories, choosing actions by UCB1,

    a* = argmax_a  Q(h, a) + c * sqrt(ln N(h) / N(h, a)),

with the observation sampled by the generative model deciding which child history
to enter. A history reached for the first time is expanded (all its actions get a
child) and valued by a rollout of the default policy to the maximum depth. Every
state a simulation passes through is kept as a particle of the history it reached,
so after the real action and observation the matching child's particles are the new
belief (no probabilities needed). When too few particles reached that child
(particle deprivation), it is reinvigorated: states drawn from the previous belief
are pushed through the real action and kept when they reproduce the observation.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass

from nesy_maniskill.policies.pomdp.framework import (
    POMDP,
    Action,
    Agent,
    Observation,
    ParticleBelief,
    State,
    paused_gc,
)


class _ActionNode:
    __slots__ = ("children", "n", "value")

    def __init__(self) -> None:
        self.n = 0
        self.value = 0.0
        self.children: dict[Observation, _HistoryNode] = {}


class _HistoryNode:
    __slots__ = ("actions", "n", "particles")

    def __init__(self) -> None:
        self.n = 0
        self.actions: dict[Action, _ActionNode] | None = None  # None until expanded
        self.particles: list[State] = []


@dataclass(frozen=True)
class ActionStats:
    """What the search learnt about one root action."""

    value: float
    visits: int


class POMCP:
    """The planner: ``plan(agent)`` searches, ``update(agent, a, o)`` moves the root.

    ``exploration_const`` is UCB1's c, on the scale of the problem's returns (Silver &
    Veness use R_hi - R_lo, the range of returns seen in rollouts). Give a budget of
    ``sims`` simulations, ``time_budget_s`` seconds, or both (whichever runs out first). ``min_particles`` is the belief size under which an update
    reinvigorates, with at most ``reinvigoration_tries`` simulated steps.
    """

    def __init__(
        self,
        *,
        exploration_const: float,
        discount: float = 0.95,
        max_depth: int = 30,
        sims: int | None = None,
        time_budget_s: float | None = None,
        min_particles: int = 100,
        reinvigoration_tries: int = 10_000,
        seed: int | None = None,
    ) -> None:
        if sims is None and time_budget_s is None:
            raise ValueError("POMCP needs a budget: sims, time_budget_s or both")
        if sims is not None and sims < 1:
            raise ValueError(f"sims must be >= 1, got {sims}")
        if time_budget_s is not None and not time_budget_s > 0:
            raise ValueError(f"time_budget_s must be > 0, got {time_budget_s}")
        if not 0 < discount <= 1:
            raise ValueError(f"discount must lie in (0, 1], got {discount}")
        if max_depth < 1 or exploration_const < 0 or min_particles < 1:
            raise ValueError("need max_depth >= 1, exploration_const >= 0, min_particles >= 1")
        self.discount, self.max_depth, self.c = discount, max_depth, exploration_const
        self.sims, self.time_budget_s = sims, time_budget_s
        self.min_particles, self.reinvigoration_tries = min_particles, reinvigoration_tries
        self.rng = random.Random(seed)
        self.root: _HistoryNode | None = None
        self._root_belief: ParticleBelief | None = None
        self.last_num_sims = 0
        self.last_planning_time = 0.0  # seconds
        self.last_max_depth = 0  # deepest tree node a simulation reached

    # ------------------------------------------------------------------ search
    def plan(self, agent: Agent) -> Action:
        """Search from the agent's belief within the budget; the action of highest value."""
        if self.root is None or self._root_belief is not agent.belief:
            self.root, self._root_belief = _HistoryNode(), agent.belief
        model, belief, rng = agent.model, agent.belief, self.rng
        t0 = time.perf_counter()
        deadline = None if self.time_budget_s is None else t0 + self.time_budget_s
        sims, self.last_max_depth = 0, 0
        with paused_gc():
            while (self.sims is None or sims < self.sims) and (
                deadline is None or time.perf_counter() < deadline
            ):
                self._simulate(model, belief.sample(rng), self.root, 0)
                sims += 1
        self.last_num_sims = sims
        self.last_planning_time = time.perf_counter() - t0
        return self.best_action()

    def best_action(self) -> Action:
        stats = self.action_stats()
        visited = {a: s for a, s in stats.items() if s.visits}
        if not visited:
            raise RuntimeError("POMCP has not simulated anything yet; call plan() first")
        return max(visited, key=lambda a: visited[a].value)

    def action_stats(self) -> dict[Action, ActionStats]:
        """Value and visit count of every root action (empty before the first plan)."""
        if self.root is None or self.root.actions is None:
            return {}
        return {a: ActionStats(n.value, n.n) for a, n in self.root.actions.items()}

    def _simulate(self, model: POMDP, state: State, node: _HistoryNode, depth: int) -> float:
        if depth >= self.max_depth or model.reward.terminal(state):
            return 0.0
        if depth > self.last_max_depth:
            self.last_max_depth = depth
        if node.actions is None:
            node.actions = {a: _ActionNode() for a in model.policy.actions(state)}
            if not node.actions:
                raise ValueError(f"the policy model offers no action in state {state!r}")
            return self._rollout(model, state, depth)
        action, child = self._ucb(node)
        nxt, obs, reward, done = model.step(state, action, self.rng)
        hist = child.children.get(obs)
        if hist is None:
            hist = child.children[obs] = _HistoryNode()
        hist.particles.append(nxt)
        ret = reward if done else reward + self.discount * self._simulate(model, nxt, hist, depth + 1)
        node.n += 1
        child.n += 1
        child.value += (ret - child.value) / child.n
        return ret

    def _ucb(self, node: _HistoryNode) -> tuple[Action, _ActionNode]:
        log_n = math.log(node.n) if node.n > 0 else 0.0
        best, best_score = None, -math.inf
        for a, child in node.actions.items():  # type: ignore[union-attr]
            if child.n == 0:
                return a, child
            score = child.value + self.c * math.sqrt(log_n / child.n)
            if score > best_score:
                best, best_score = (a, child), score
        return best  # type: ignore[return-value]

    def _rollout(self, model: POMDP, state: State, depth: int) -> float:
        total, scale, rng = 0.0, 1.0, self.rng
        rollout, step = model.policy.rollout, model.step_unobserved
        while depth < self.max_depth:
            state, reward, done = step(state, rollout(state, rng), rng)
            total += scale * reward
            if done:
                break
            scale *= self.discount
            depth += 1
        return total

    # ------------------------------------------------------------------ belief
    def update(self, agent: Agent, action: Action, observation: Observation) -> None:
        """Make the child history of ``(action, observation)`` the root and the agent's belief.

        Raises ``ValueError`` when no particle can be found for that history.
        """
        if self.root is None or self._root_belief is not agent.belief:
            raise RuntimeError("update() must follow plan() on the same agent belief")
        child = self.root.actions.get(action) if self.root.actions else None
        node = child.children.get(observation) if child is not None else None
        if node is None:
            node = _HistoryNode()
        particles = list(node.particles)
        if len(particles) < self.min_particles:
            particles += self._reinvigorate(agent, action, observation,
                                            self.min_particles - len(particles))
        if not particles:
            raise ValueError(
                f"particle deprivation: no simulated state reproduces observation {observation!r} "
                f"after {action!r} within {self.reinvigoration_tries} tries"
            )
        belief = ParticleBelief(particles)
        agent.set_belief(belief)
        agent.record(action, observation)
        self.root, self._root_belief = node, belief

    def _reinvigorate(
        self, agent: Agent, action: Action, observation: Observation, want: int
    ) -> list[State]:
        found: list[State] = []
        model, belief, rng = agent.model, agent.belief, self.rng
        for _ in range(self.reinvigoration_tries):
            nxt, obs, _, _ = model.step(belief.sample(rng), action, rng)
            if obs == observation:
                found.append(nxt)
                if len(found) >= want:
                    break
        return found
