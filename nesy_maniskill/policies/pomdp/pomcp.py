"""POMCP (Silver & Veness, 2010): Monte-Carlo tree search over histories.

Each simulation draws a state from the root belief and descends the tree of
action-observation histories, choosing actions by UCB1,

    a* = argmax_a  Q(h, a) + c * sqrt(ln N(h) / N(h, a)),

with the observation sampled by the generative model deciding which child history
to enter. A history reached for the first time is expanded (all its actions get a
count and a value) and valued by a rollout of the default policy to the maximum
depth. Every state a simulation reaches after the root's action is kept as a particle
of that child history, so after the real action and observation the matching child's
particles are the new belief (no probabilities needed). Silver & Veness keep particles
at every depth; only the root's children ever become a belief, and a reused subtree
collects its children's particles in the next search, so deeper ones are not kept. When too few particles reached that child
(particle deprivation), it is reinvigorated: states drawn from the previous belief
are pushed through the real action and kept when they reproduce the observation.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Sequence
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


class _Node:
    """A history: visit count, per-action counts and values, child histories, particles.

    Per-action statistics are two lists rather than an object per action, and children
    and particles are made when first needed: a search creates one node per simulation,
    and every container it allocates is one more object for the garbage collector to
    walk when the search ends.
    """

    __slots__ = ("actions", "children", "n", "na", "particles", "q")

    def __init__(self) -> None:
        self.n = 0
        self.actions: Sequence[Action] | None = None  # None until expanded
        self.na: list[int] = []
        self.q: list[float] = []
        self.children: dict[tuple[int, Observation], _Node] | None = None
        self.particles: list[State] | None = None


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
        self.root: _Node | None = None
        self._root_belief: ParticleBelief | None = None
        self.last_num_sims = 0
        self.last_planning_time = 0.0  # seconds
        self.last_max_depth = 0  # deepest tree node a simulation reached

    # ------------------------------------------------------------------ search
    def plan(self, agent: Agent) -> Action:
        """Search from the agent's belief within the budget; the action of highest value."""
        if self.root is None or self._root_belief is not agent.belief:
            self.root, self._root_belief = _Node(), agent.belief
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
        root = self.root
        if root is None or root.actions is None:
            return {}
        return {a: ActionStats(q, n) for a, q, n in zip(root.actions, root.q, root.na, strict=True)}

    def _simulate(self, model: POMDP, state: State, node: _Node, depth: int) -> float:
        if depth >= self.max_depth or model.reward.terminal(state):
            return 0.0
        if depth > self.last_max_depth:
            self.last_max_depth = depth
        if node.actions is None:
            actions = model.policy.actions(state)
            if not actions:
                raise ValueError(f"the policy model offers no action in state {state!r}")
            node.actions, node.na, node.q = actions, [0] * len(actions), [0.0] * len(actions)
            return self._rollout(model, state, depth)
        i = self._ucb(node)
        nxt, obs, reward, done = model.step(state, node.actions[i], self.rng)
        if node.children is None:
            node.children = {}
        child = node.children.get((i, obs))
        if child is None:
            child = node.children[(i, obs)] = _Node()
        if depth == 0:  # only the root's children can become the next belief
            if child.particles is None:
                child.particles = [nxt]
            else:
                child.particles.append(nxt)
        ret = reward if done else reward + self.discount * self._simulate(model, nxt, child, depth + 1)
        node.n += 1
        n = node.na[i] = node.na[i] + 1
        node.q[i] += (ret - node.q[i]) / n
        return ret

    def _ucb(self, node: _Node) -> int:
        na, q, c = node.na, node.q, self.c
        log_n = math.log(node.n) if node.n > 0 else 0.0
        best, best_score = 0, -math.inf
        for i, n in enumerate(na):
            if n == 0:
                return i
            score = q[i] + c * math.sqrt(log_n / n)
            if score > best_score:
                best, best_score = i, score
        return best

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
        root = self.root
        if root is None or self._root_belief is not agent.belief:
            raise RuntimeError("update() must follow plan() on the same agent belief")
        node = None
        if root.actions is not None and root.children is not None and action in root.actions:
            node = root.children.get((list(root.actions).index(action), observation))
        if node is None:
            node = _Node()
        particles = list(node.particles or ())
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
