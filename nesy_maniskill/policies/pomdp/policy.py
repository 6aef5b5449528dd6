"""``pomcp`` and ``despot``: the online POMDP baselines as project policies.

They see what ``nesy`` sees (the runner's newest belief and the last skill outcome)
and act through the same skills. Each decision:

1. tracks what the gripper holds from the last :class:`ActionOutcome`, as ``nesy``
   does (the perception's On atoms about a held object are ignored);
2. **re-initialises** the particle belief from the newest perception (weighted
   configurations sampled from its On marginals, :meth:`StackingWorld.particle_belief`)
   rather than filtering the previous one: the runner's perception already fuses
   closer looks into the belief it hands over, so filtering our own particles through
   the same evidence would count it twice;
3. stops when the particles put at least ``stop_at`` on the goal holding; otherwise it
   searches from the particles where the goal does not hold yet (in the others every
   action is worth the same, nothing) and returns the best root action.

Budgets: ``sims`` simulations (POMCP) or trials (DESPOT) per decision, so the same seed
is the same episode however loaded the machine is (the shipped settings, about what 1 s
of search gave on this machine: ``policies/pomcp.yaml``, ``policies/despot.yaml``);
``time_budget_s`` seconds, alone or with ``sims`` (whichever runs out first), remains an
option for timing studies, never a protocol's setting.

What a decision records in :attr:`Decision.info` (the runner stores it with every
decision): ``sims``, the search's simulations (POMCP) or trials (DESPOT), and
``search_ms``, the search's wall time (the decision's ``plan_ms`` adds particle
sampling); both solvers also give ``U_on``, ``p_goal`` and ``particles``. POMCP adds
``value``, ``q`` (per root action: value, visits) and ``depth`` (the deepest tree node);
DESPOT adds ``lower``/``upper`` (the root's bounds), ``bounds`` (per root action),
``nodes`` (belief nodes made), ``steps`` (scenario steps simulated) and
``used_default``. A decision that stops because the goal holds searches nothing and
has neither ``sims`` nor ``search_ms``.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from nesy_maniskill.planning import load_domain
from nesy_maniskill.policies.base import Decision, Policy, Refusals, held_after
from nesy_maniskill.policies.pomdp.despot import DESPOT
from nesy_maniskill.policies.pomdp.despot_search import warm_up
from nesy_maniskill.policies.pomdp.framework import Agent, ParticleBelief
from nesy_maniskill.policies.pomdp.pomcp import POMCP
from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
from nesy_maniskill.policies.pomdp.stacking_world import (
    StackingModelConfig,
    StackingUpperBound,
    StackingWorld,
)
from nesy_maniskill.policies.registry import register_policy
from nesy_maniskill.seeding import derive_rng, derive_seed
from nesy_maniskill.symbolic.actions import ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import GroundAtom, ProbabilisticSymbolicState, Relation
from nesy_maniskill.symbolic.uncertainty import AtomSubset, state_uncertainty


@dataclass(frozen=True)
class SearchConfig:
    """Settings both solvers share (``model`` may be given as a mapping, as in the YAMLs);
    ``seed`` is mixed with each episode's seed into the particle and search streams."""

    time_budget_s: float | None = None
    sims: int | None = None
    discount: float = 0.95
    max_depth: int = 30
    particles: int = 1000
    stop_at: float = 0.9
    seed: int = 0
    model: StackingModelConfig = field(default_factory=StackingModelConfig)

    def __post_init__(self) -> None:
        if isinstance(self.model, Mapping):
            object.__setattr__(self, "model", StackingModelConfig(**self.model))
        elif not isinstance(self.model, StackingModelConfig):
            raise ValueError(f"model must be a mapping of StackingModelConfig settings, got {self.model!r}")
        if self.time_budget_s is None and self.sims is None:
            raise ValueError("give a budget: time_budget_s, sims or both")
        if self.particles < 1:
            raise ValueError(f"particles must be >= 1, got {self.particles}")
        if not 0 < self.stop_at <= 1:
            raise ValueError(f"stop_at must lie in (0, 1], got {self.stop_at}")


@dataclass(frozen=True)
class POMCPConfig(SearchConfig):
    """``policies/pomcp.yaml``; ``exploration_const`` is UCB1's c.

    Silver & Veness set c to R_hi - R_lo, the range of returns rollouts reach; the
    greedy rollouts on the benchmark's beliefs span about 60 (3 objects) to 100 (10
    objects). Half of that is the default: with the ~10^3 simulations a decision
    affords, the full range lets exploring failing actions drag the averaged values
    down until a useless look outranks the right pick (measured on certain beliefs).
    """

    sims: int | None = 20_000
    exploration_const: float = 50.0


@dataclass(frozen=True)
class DESPOTConfig(SearchConfig):
    """``policies/despot.yaml``; ``sims`` counts trials, ``pruning_constant`` is lambda."""

    sims: int | None = 1_000
    scenarios: int = 500
    xi: float = 0.95
    pruning_constant: float = 0.01


class _SearchPolicy(Policy):
    config_type: type[SearchConfig] = SearchConfig

    def __init__(self, config: SearchConfig | None = None, **settings) -> None:
        self.config = replace(config or self.config_type(), **settings)
        self.world: StackingWorld | None = None

    def reset(self, objects: tuple[str, ...], goal: tuple[GroundAtom, ...], seed: int) -> None:
        load_domain()  # the goal check parses the PDDL domain once, outside the first decision
        self.world = StackingWorld(objects, goal, self.config.model)
        self.holding: str | None = None
        self.refused = Refusals()
        self.rng = derive_rng(seed, self.config.seed, "particles")
        self.planner = self._planner(derive_seed(seed, self.config.seed, "search"))

    @abstractmethod
    def _planner(self, seed: int) -> POMCP | DESPOT:
        """The episode's solver, built from the config, its random stream seeded by ``seed``."""

    def _track(self, last: ActionOutcome | None) -> str | None:
        """The hand and the refused actions after ``last``. The model's pick and place
        failures do not depend on the estimate; the skills' refusals do, so a refused
        action is left out until the refusal rule frees it (:class:`Refusals`: new
        information about its objects, or a changed world around it)."""
        if last is None:
            return None
        self.holding = held_after(self.holding, last)
        self.refused = self.refused.after(last)
        return None if last.success else f"{last.action} failed ({last.failure})"

    def act(self, belief: ProbabilisticSymbolicState, last: ActionOutcome | None = None) -> Decision:
        if self.world is None:
            raise RuntimeError(f"{self.name}: call reset(objects, goal, seed) before act()")
        t0 = time.perf_counter()
        cfg, world = self.config, self.world
        notes = [n for n in (self._track(last),) if n]
        u_on = state_uncertainty(belief, AtomSubset.of_relations(Relation.ON))
        particles = world.particle_belief(belief, cfg.particles, self.rng, self.holding)
        p_goal = particles.probability(world.goal_holds)
        info: dict = {"U_on": u_on, "p_goal": p_goal, "particles": cfg.particles}
        if p_goal >= cfg.stop_at:
            why = f"goal holds with probability {p_goal:.2f} >= stop_at {cfg.stop_at}"
            return self._decide(None, notes + [why], t0, u_on, info)
        live = [(s, w) for s, w in zip(particles.particles, particles.weights, strict=True)
                if not world.goal_holds(s)]
        if self.refused.barred:
            info["refused"] = self.refused.why()
        agent = Agent(StackingPOMDP.of(world, belief, self.holding, self.refused.actions),
                      ParticleBelief([s for s, _ in live], [w for _, w in live]))
        action = world.actions[self.planner.plan(agent)]
        info.update(sims=self.planner.last_num_sims, search_ms=self.planner.last_planning_time * 1e3)
        why = self._explain(action, info)
        return self._decide(action, notes + [why], t0, u_on, info)

    @abstractmethod
    def _explain(self, action: SymbolicAction, info: dict) -> str:
        """The decision's reason; adds the solver's own figures to ``info``."""

    def _decide(self, action: SymbolicAction | None, notes: list[str], t0: float, u: float, info: dict) -> Decision:
        return Decision(action, "; ".join(notes), (time.perf_counter() - t0) * 1e3, u, info)


@register_policy("pomcp")
class POMCPPolicy(_SearchPolicy):
    """``pomcp``: POMCP over the stacking POMDP, greedy stacking rollouts."""

    config_type = POMCPConfig

    def _planner(self, seed: int) -> POMCP:
        c = self.config
        return POMCP(discount=c.discount, max_depth=c.max_depth, exploration_const=c.exploration_const,
                     sims=c.sims, time_budget_s=c.time_budget_s, seed=seed)

    def _explain(self, action: SymbolicAction, info: dict) -> str:
        stats = self.planner.action_stats()
        world = self.world
        q = {str(world.actions[a]): (round(s.value, 3), s.visits) for a, s in stats.items() if s.visits}
        best = q[str(action)]
        info.update(value=best[0], q=q, depth=self.planner.last_max_depth)
        return (f"POMCP: {action} has the highest value {best[0]:.1f} ({best[1]} of "
                f"{info['sims']} simulations); P(goal) = {info['p_goal']:.2f}")


@register_policy("despot")
class DESPOTPolicy(_SearchPolicy):
    """``despot``: AR-DESPOT over the stacking POMDP, greedy mode-state default policy; its
    :class:`StackingUpperBound` lets :class:`DESPOT` plan with the compiled search."""

    config_type = DESPOTConfig

    def _planner(self, seed: int) -> DESPOT:
        warm_up()  # compiled (or loaded from numba's cache) outside any decision
        c, world = self.config, self.world
        return DESPOT(StackingUpperBound(world, c.discount),
                      scenarios=c.scenarios, discount=c.discount, max_depth=c.max_depth, xi=c.xi,
                      pruning_constant=c.pruning_constant, trials=c.sims,
                      time_budget_s=c.time_budget_s, seed=seed)

    def _explain(self, action: SymbolicAction, info: dict) -> str:
        p, world = self.planner, self.world
        bounds = {str(world.actions[a]): (round(lo, 3), round(hi, 3))
                  for a, (lo, hi) in p.action_bounds().items()}
        root = p.root
        info.update(lower=root.lower, upper=root.upper, bounds=bounds, nodes=p.last_nodes,
                    steps=p.last_steps, used_default=p.last_used_default)
        src = ("the default policy's: no tree policy beats it by more than its regularisation"
               if p.last_used_default else "highest lower bound of the tree")
        return (f"DESPOT: {action} ({src}); value in [{root.lower:.1f}, {root.upper:.1f}] after "
                f"{info['sims']} trials; P(goal) = {info['p_goal']:.2f}")
