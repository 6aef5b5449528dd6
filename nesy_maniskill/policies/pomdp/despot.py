"""AR-DESPOT (Ye, Somani, Hsu & Lee, JAIR 2017): anytime regularised DESPOT.

A DESPOT is the belief tree restricted to ``K`` sampled *scenarios*: a start state
drawn from the belief plus a fixed stream of random numbers per depth, so that
simulating a scenario under an action sequence is deterministic. Each node ``b``
holds the scenarios consistent with its history, ``Phi_b``, and the search maximises
the regularised weighted discounted utility

    nu(pi) = (1/K) sum_{phi} sum_t gamma^t r_t(phi, pi)  -  lambda * |pi|

over policy trees ``pi`` (``|pi|`` = the number of belief nodes they use; ``lambda``
trades value against policy size, the paper's guard against overfitting ``K``
scenarios). Every node keeps a lower bound ``l(b)``, from the default policy, and an
upper bound ``mu(b)``, from an optimistic per-scenario value; both are weighted by
``|Phi_b| / K`` and discounted to the root, so children's bounds add up. Trials
descend along the action of highest upper bound and the child of highest *excess
uncertainty* ``E(b) = mu(b) - l(b) - (|Phi_b| / K) xi (mu(b0) - l(b0))``, expand the
leaf they end at, and back the bounds up. A node whose subtree cannot beat its
ancestor's default policy by more than the regularisation it would cost is pruned to
its default policy (``PRUNE`` of the paper). The search stops when the root's gap
closes, the budget runs out, or a trial can change nothing; the answer is the root
action of highest lower bound, or the default policy's action if that is better.

The default policy is history-based (:meth:`PolicyModel.default_action`): at each
node one action for all its scenarios, so the lower bound is the value of a policy
the agent could really follow.

**Batched.** A node keeps its scenarios as *classes*, one per distinct state with the
ids of the scenarios in it (a node's K scenarios usually share one or two states), and
one :meth:`POMDP.step_batch` call steps a state under an action for all K scenarios at
once, memoised per (state, depth, action): a class's step is then an index into that
batch, and its children are its ids grouped by observation. The default policy's value
of a class alone, per scenario, is memoised per (state, depth) as a K-vector when the
policy draws nothing; a node's default value is memoised by its classes and depth (many
children are alike: an uninformative look leaves its node's scenarios as they were).
The values are those of the one-scenario-at-a-time search this replaced (its text is
the oracle of ``tests/policies/test_pomdp_despot_batch.py``), up to the order of float
additions.

**Compiled.** For the stacking POMDP with its own bound (:class:`StackingUpperBound`,
as the ``despot`` policy plans) and at most :data:`~.stacking_jit.MAX_OBJECTS` objects,
``plan`` runs the same search compiled with numba (:mod:`.despot_jit`, tested against
the scalar oracle and this module's search: same action, trials and nodes, bounds to
1e-9), 11-38x faster than this one on CPU time (3-10 objects, K = 500; figures in
:mod:`.despot_jit`). Every other model (Tiger, or stacking with another bound) takes
the batched path here.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable

import numpy as np

from nesy_maniskill.policies.pomdp.despot_search import Search
from nesy_maniskill.policies.pomdp.framework import (
    POMDP,
    Action,
    Agent,
    BatchStep,
    Draws,
    Observation,
    State,
    paused_gc,
)
from nesy_maniskill.policies.pomdp.stacking_jit import MAX_OBJECTS, world_arrays
from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
from nesy_maniskill.policies.pomdp.stacking_world import StackingUpperBound

UpperBound = Callable[[State, int], float]
"""``upper_bound(state, steps_left)``: no policy earns more (discounted, from now) from
``state`` within ``steps_left`` steps, whatever the random outcomes."""

STEP_DRAWS = 6  # uniforms a scenario offers one simulated step (transition + observation)
POLICY_DRAWS = 1  # uniforms it offers the default policy at one depth

Classes = tuple[tuple[State, np.ndarray], ...]
"""A node's scenarios: each distinct state with the ids of the scenarios in it (ascending),
classes ordered by their first id, so that the first class is the first scenario's."""


class _Branch:
    """An action at a belief node: its regularised weighted reward and child beliefs."""

    __slots__ = ("children", "raw", "reward")

    def __init__(self, reward: float, raw: float, children: dict[Observation, _Node]) -> None:
        self.reward, self.raw, self.children = reward, raw, children

    def lower(self) -> float:
        return self.reward + sum(c.lower for c in self.children.values())

    def upper(self) -> float:
        return self.reward + sum(c.upper for c in self.children.values())

    def upper_raw(self) -> float:
        return self.raw + sum(c.upper_raw for c in self.children.values())


class _Node:
    __slots__ = ("branches", "classes", "default", "default_raw", "depth", "lower", "parent",
                 "pruned", "size", "upper", "upper_raw")

    def __init__(self, depth: int, classes: Classes, parent: _Node | None) -> None:
        self.depth, self.classes, self.parent = depth, classes, parent
        self.size = sum(len(ids) for _, ids in classes)
        self.branches: dict[Action, _Branch] | None = None
        self.pruned = False
        self.default = self.default_raw = self.lower = self.upper = self.upper_raw = 0.0


class _Step:
    """A memoised :class:`BatchStep` with its rows' child key (observation and outcome)."""

    __slots__ = ("batch", "key", "same")

    def __init__(self, batch: BatchStep) -> None:
        self.batch = batch
        if batch.obs.dtype == object:  # a model without a vectorised step: keys in Python
            self.key = None
            self.same = False
        else:
            self.key = batch.obs.astype(np.int64) * len(batch.states) + batch.which
            self.same = bool((self.key == self.key[0]).all())

    def split(self, ids: np.ndarray) -> list[tuple[Observation, int, np.ndarray]]:
        """``ids`` grouped by (observation, outcome): ``(obs, outcome, ids)`` per group."""
        b = self.batch
        if self.same:
            return [(b.obs[0].item(), int(b.which[0]), ids)]
        if self.key is None:
            groups: dict[tuple[Observation, int], list[int]] = {}
            for i, key in enumerate(zip(b.obs[ids].tolist(), b.which[ids].tolist(), strict=True)):
                groups.setdefault(key, []).append(i)
            return [(o, j, ids[np.asarray(ix)]) for (o, j), ix in groups.items()]
        key = self.key[ids]
        k0 = key[0]
        if (key == k0).all():
            return [(b.obs[ids[0]].item(), int(b.which[ids[0]]), ids)]
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        return [(b.obs[ids[f]].item(), int(b.which[ids[f]]), ids[inv == i])
                for i, f in enumerate(first.tolist())]


class _Root:
    """What the compiled search leaves of its tree: the root's bounds and its actions'."""

    __slots__ = ("bounds", "lower", "upper")

    def __init__(self, lower: float, upper: float, bounds: dict[Action, tuple[float, float]]) -> None:
        self.lower, self.upper, self.bounds = lower, upper, bounds


class DESPOT:
    """The planner: ``plan(agent)`` builds a DESPOT and answers; ``update`` filters the belief.

    The first trial always runs to its end, so every answer rests on an expanded root
    (a loaded machine can spend a short budget on the root's bounds alone); after it, the
    time budget is checked before every node expansion, so a decision overruns the budget
    by at most one expansion, or by the first trial.

    ``scenarios`` is K; ``xi`` the target gap fraction (0 < xi < 1); ``pruning_constant``
    is lambda. Give a budget of ``trials``, ``time_budget_s`` seconds, or both.
    ``upper_bound`` is the problem's optimistic value (see :data:`UpperBound`).
    """

    def __init__(
        self,
        upper_bound: UpperBound,
        *,
        scenarios: int = 500,
        discount: float = 0.95,
        max_depth: int = 30,
        xi: float = 0.95,
        pruning_constant: float = 0.01,
        gap_tolerance: float = 1e-3,
        trials: int | None = None,
        time_budget_s: float | None = None,
        seed: int | None = None,
    ) -> None:
        if trials is None and time_budget_s is None:
            raise ValueError("DESPOT needs a budget: trials, time_budget_s or both")
        if trials is not None and trials < 1:
            raise ValueError(f"trials must be >= 1, got {trials}")
        if time_budget_s is not None and not time_budget_s > 0:
            raise ValueError(f"time_budget_s must be > 0, got {time_budget_s}")
        if scenarios < 1 or max_depth < 1:
            raise ValueError(f"need scenarios >= 1 and max_depth >= 1, got {scenarios}, {max_depth}")
        if not 0 < discount <= 1 or not 0 < xi < 1 or pruning_constant < 0:
            raise ValueError("need 0 < discount <= 1, 0 < xi < 1 and pruning_constant >= 0")
        self.upper_bound = upper_bound
        self.k, self.discount, self.max_depth = scenarios, discount, max_depth
        self.xi, self.lam, self.gap_tolerance = xi, pruning_constant, gap_tolerance
        self.trials, self.time_budget_s = trials, time_budget_s
        self.rng = random.Random(seed)
        self._scale = [discount**d / scenarios for d in range(max_depth + 1)]
        self.root: _Node | _Root | None = None
        self.last_num_sims = 0  # trials
        self.last_planning_time = 0.0  # seconds
        self.last_steps = 0  # scenario steps simulated (K per batched step)
        self.last_nodes = 0
        self.last_used_default = False

    # ------------------------------------------------------------------ search
    def plan(self, agent: Agent) -> Action:
        t0 = time.perf_counter()
        deadline = None if self.time_budget_s is None else t0 + self.time_budget_s
        self.model: POMDP = agent.model
        gen = np.random.default_rng(self.rng.getrandbits(63))
        # every depth's numbers up front: [depth, scenario, i]; steps first, then the policy's
        self._step_u = gen.random((self.max_depth, self.k, STEP_DRAWS))
        if self._compiled():
            return self._plan_compiled(agent, t0, deadline)
        self._policy_u = gen.random((self.max_depth, self.k, POLICY_DRAWS)).tolist()
        self.last_steps, self.last_nodes = 0, 0
        # A step is a function of (scenario, state, depth, action) only: one batch per
        # (state, depth, action) serves every node that meets the state there.
        self._steps: dict[tuple[State, int, Action], _Step] = {}
        self._alone: dict[tuple[State, int], np.ndarray] = {}
        self._defaults: dict[tuple, float] = {}
        self._uppers: dict[tuple[State, int], float] = {}
        starts = agent.belief.draw(self.k, self.rng)
        by_state: dict[State, list[int]] = {}
        for k, st in enumerate(starts):
            if not self.model.reward.terminal(st):
                by_state.setdefault(st, []).append(k)
        if not by_state:
            raise ValueError("every sampled scenario is already terminal: nothing to plan")
        trials = 0
        with paused_gc():
            live = tuple((st, np.asarray(ids, dtype=np.intp)) for st, ids in by_state.items())
            self.root = root = self._new_node(0, live, None)
            # the first trial always runs to its end: a loaded machine may spend the whole
            # budget on the root's bounds, and an answer needs at least one expanded root
            while (self.trials is None or trials < self.trials) and (
                trials == 0 or deadline is None or time.perf_counter() < deadline
            ) and root.upper - root.lower > self.gap_tolerance:
                leaf, changed = self._explore(root, deadline if trials else None)
                trials += 1
                if not changed:
                    break  # the excess-uncertainty walk is stuck: no trial can improve the tree
                self._backup(leaf)
        self.last_num_sims = trials
        self.last_planning_time = time.perf_counter() - t0
        return self._answer(root)

    def _compiled(self) -> bool:
        """Whether the compiled stacking search (:mod:`.despot_jit`) can run this plan."""
        ub = self.upper_bound
        return (isinstance(self.model, StackingPOMDP) and isinstance(ub, StackingUpperBound)
                and self.model.transition.w is ub.world and ub.discount == self.discount
                and ub.world.n <= MAX_OBJECTS)

    def _plan_compiled(self, agent: Agent, t0: float, deadline: float | None) -> Action:
        starts = agent.belief.draw(self.k, self.rng)
        live = [(k, st) for k, st in enumerate(starts) if not self.model.reward.terminal(st)]
        if not live:
            raise ValueError("every sampled scenario is already terminal: nothing to plan")
        search = Search(world_arrays(self.model), self._step_u,  # type: ignore[arg-type]
                                   np.array(self._scale), self.upper_bound.table(self.max_depth),  # type: ignore[attr-defined]
                                   self.xi, self.lam, len(live[0][1]))
        (action, used_default, trials, nodes, steps, lower, upper, acts, lows, ups) = search.run(
            np.array([st for _, st in live], dtype=np.int64), np.array([k for k, _ in live], dtype=np.int64),
            -1 if self.trials is None else self.trials, math.inf if deadline is None else deadline,
            self.gap_tolerance)
        self.root = _Root(lower, upper, {int(a): (lo, hi) for a, lo, hi in
                                         zip(acts.tolist(), lows.tolist(), ups.tolist(), strict=True)})
        self.last_num_sims, self.last_nodes, self.last_steps = trials, nodes, steps
        self.last_used_default = bool(used_default)
        self.last_planning_time = time.perf_counter() - t0
        return int(action)

    def _answer(self, root: _Node) -> Action:
        best, best_lower = None, -math.inf
        for a, br in (root.branches or {}).items():
            lo = br.lower()
            if lo > best_lower:
                best, best_lower = a, lo
        self.last_used_default = best is None or root.default > best_lower
        if self.last_used_default:
            return self._default_action(root)
        return best

    def action_bounds(self) -> dict[Action, tuple[float, float]]:
        """``(lower, upper)`` of every root action after the last plan (values, not weights)."""
        if isinstance(self.root, _Root):
            return dict(self.root.bounds)
        if self.root is None or self.root.branches is None:
            return {}
        return {a: (br.lower(), br.upper()) for a, br in self.root.branches.items()}

    def _explore(self, b: _Node, deadline: float | None) -> tuple[_Node, bool]:
        """One trial's descent; it expands every leaf it meets until the time is up."""
        changed = False
        while b.depth < self.max_depth and not b.pruned and self._excess(b) > 0:
            if self._prune(b):
                return b, True
            if b.branches is None:
                if deadline is not None and time.perf_counter() >= deadline:
                    break  # an expansion can take long (|A| x |Phi_b| steps): stay in budget
                self._expand(b)
                changed = True
            branch = max(b.branches.values(), key=_Branch.upper)  # type: ignore[union-attr]
            if not branch.children:
                break
            b = max(branch.children.values(), key=self._excess)
        return b, changed

    def _excess(self, b: _Node) -> float:
        root = self.root
        weight = b.size / self.k
        return b.upper - b.lower - weight * self.xi * (root.upper - root.lower)  # type: ignore[union-attr]

    def _prune(self, b: _Node) -> bool:
        """Turn ``b`` and then its ancestors into default-policy leaves while they are blocked."""
        if self.lam == 0:
            return False
        blocked = False
        x: _Node | None = b
        while x is not None and self._blocked(x):
            x.branches, x.pruned = None, True
            x.lower = x.upper = x.default
            x.upper_raw = x.default_raw
            self._backup(x)
            blocked = True
            x = x.parent
        return blocked

    def _blocked(self, x: _Node) -> bool:
        """Some ancestor's default policy is within ``lambda * path length`` of its upper bound."""
        y = x.parent
        while y is not None:
            if y.upper_raw - y.default_raw <= self.lam * (x.depth - y.depth):
                return True
            y = y.parent
        return False

    def _backup(self, b: _Node) -> None:
        node: _Node | None = b if b.branches is not None else b.parent
        while node is not None:
            if node.branches is not None:
                node.lower = max(node.default, max(br.lower() for br in node.branches.values()))
                node.upper = max(node.default, max(br.upper() for br in node.branches.values()))
                node.upper_raw = max(node.default_raw,
                                     max(br.upper_raw() for br in node.branches.values()))
            node = node.parent

    # ------------------------------------------------------------------ nodes
    def _expand(self, b: _Node) -> None:
        d, scale = b.depth, self._scale[b.depth]
        branches: dict[Action, _Branch] = {}
        for a in self.model.policy.actions(b.classes[0][0]):
            total, groups = self._branch(b.classes, d, a)
            children = {o: self._new_node(d + 1, g, b) for o, g in groups}
            branches[a] = _Branch(scale * total - self.lam, scale * total, children)
        if not branches:
            raise ValueError(f"the policy model offers no action in state {b.classes[0][0]!r}")
        b.branches = branches

    def _branch(self, classes: Classes, d: int, a: Action) -> tuple[float, list[tuple[Observation, Classes]]]:
        """Step every scenario of ``classes`` under ``a`` at depth ``d``: the summed reward and
        the non-terminal scenarios grouped by observation, groups in order of first id."""
        total = 0.0
        out: dict[Observation, dict[State, list[np.ndarray]]] = {}
        for st, ids in classes:
            memo = self._step(st, d, a)
            step = memo.batch
            for o, j, sub in memo.split(ids):
                total += step.rewards[j] * len(sub)
                if not step.done[j]:
                    out.setdefault(o, {}).setdefault(step.states[j], []).append(sub)
        groups = []
        for o, by_state in out.items():
            cls = [(ns, parts[0] if len(parts) == 1 else np.sort(np.concatenate(parts)))
                   for ns, parts in by_state.items()]
            cls.sort(key=lambda c: c[1][0])
            groups.append((o, tuple(cls)))
        groups.sort(key=lambda g: g[1][0][1][0])
        return total, groups

    def _new_node(self, depth: int, classes: Classes, parent: _Node | None) -> _Node:
        node = _Node(depth, classes, parent)
        self.last_nodes += 1
        steps = self.max_depth - depth
        if steps > 0:
            raw = self._default_value(classes, depth)
            up = self._scale[depth] * sum(self._upper(st, steps) * len(ids) for st, ids in classes)
        else:
            raw = up = 0.0
        node.default_raw, node.default = raw, raw - self.lam
        node.lower = node.default
        node.upper_raw = max(up, raw)
        node.upper = max(up - self.lam, node.default)
        return node

    def _upper(self, s: State, steps: int) -> float:
        u = self._uppers.get((s, steps))
        if u is None:
            u = self._uppers[(s, steps)] = self.upper_bound(s, steps)
        return u

    def _default_action(self, b: _Node) -> Action:
        return self._group_action(b.classes, b.depth)

    def _group_action(self, classes: Classes, depth: int) -> Action:
        first = min(int(ids[0]) for _, ids in classes)
        return self.model.policy.default_action([(st, len(ids)) for st, ids in classes],
                                                Draws(self._policy_u[depth][first]))

    def _step(self, s: State, d: int, a: Action) -> _Step:
        key = (s, d, a)
        out = self._steps.get(key)
        if out is None:
            out = self._steps[key] = _Step(self.model.step_batch(s, a, self._step_u[d]))
            self.last_steps += self.k
        return out

    def _default_value(self, classes: Classes, depth: int) -> float:
        """The weighted discounted value of the default policy from ``depth`` to the horizon.

        The policy acts once per group of scenarios sharing a history; groups split by
        observation as they go, and each group's value is memoised by its classes and
        depth. A group in one state, when the policy draws nothing, acts as each of its
        scenarios would alone (:meth:`_alone_values`).
        """
        if depth >= self.max_depth:
            return 0.0
        if len(classes) == 1 and self.model.policy.deterministic_rollout:
            st, ids = classes[0]
            return float(self._alone_values(st, depth)[ids].sum())
        key = (depth, tuple((st, ids.tobytes()) for st, ids in classes))
        value = self._defaults.get(key)
        if value is None:
            reward, children = self._branch(classes, depth, self._group_action(classes, depth))
            value = self._scale[depth] * reward + sum(self._default_value(c, depth + 1)
                                                      for _, c in children)
            self._defaults[key] = value
        return value

    def _alone_values(self, s: State, d: int) -> np.ndarray:
        """Every scenario's weighted value of following the (draw-free) default policy alone
        from ``s`` at depth ``d``: a K-vector, memoised per (state, depth)."""
        v = self._alone.get((s, d))
        if v is not None:
            return v
        if d >= self.max_depth:
            v = np.zeros(self.k)
        else:
            step = self._step(s, d, self.model.policy.rollout(s, Draws(self._policy_u[d][0]))).batch
            scale = self._scale[d]
            outcomes = [scale * r if done else scale * r + self._alone_values(nxt, d + 1)
                        for nxt, r, done in zip(step.states, step.rewards, step.done, strict=True)]
            if len(outcomes) == 1:
                v = outcomes[0] if isinstance(outcomes[0], np.ndarray) else np.full(self.k, outcomes[0])
            else:
                v = np.choose(step.which, [np.broadcast_to(o, (self.k,)) for o in outcomes])
        self._alone[(s, d)] = v
        return v

    # ------------------------------------------------------------------ belief
    def update(self, agent: Agent, action: Action, observation: Observation) -> None:
        """Filter the agent's belief through ``(action, observation)``; the next plan starts afresh."""
        agent.set_belief(agent.belief.update(agent.model, action, observation, self.rng))
        agent.record(action, observation)
        self.root = None
