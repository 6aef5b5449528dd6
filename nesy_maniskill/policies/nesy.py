"""The uncertainty-aware neuro-symbolic policy and its ablations.

Each decision (the paper's closed loop, with execution monitoring added):

1. split the belief's atoms at ``tau_plan`` into certain-true, certain-false and uncertain;
2. plan on the certain state (optimal A*, :mod:`nesy_maniskill.planning`);
3. find the *critical* uncertain atoms: those in the goal, those about objects the plan
   touches, and those whose flip would change the plan's first action;
4. if any are critical and the retry budget allows, take the information action with
   the best value of information per cost (``look_closer`` on the object, or
   ``push_obstacle`` when the object is mostly hidden behind a neighbour);
5. otherwise execute the plan's first action; the next decision checks that action's
   expected effects against the new belief and replans (every decision replans). An
   action on an object the perception gave no estimate cannot run (the skills need its
   position): the policy looks closer at located objects instead, whose wrist views may
   show it, within the same budget, and stops, saying which object is missing, when
   the budget is spent or information gathering is off.

By default each decision plans on the newest perception alone, as the paper's loop does.
With ``belief_memory > 0`` the policy keeps its own belief across decisions (a discrete
Bayes filter): the last belief's log-odds, shrunk by ``belief_memory`` towards 0.5 and
with the executed action's expected effects set to ``effect_confidence``, is fused with the
new perception. Under perception whose noise is drawn afresh every time, this stops a
finished step from being undone because one noisy look failed to confirm it.

Value of information is approximated by the entropy (bits) of the critical atoms an
action observes, weighted by how much the action is expected to reveal: a closer look
reveals most about visible objects, a push most about hidden ones. This is cheap (no
nested planning per hypothetical observation) and ranks actions the way the exact
myopic VOI does when observations are near-noiseless.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from nesy_maniskill.planning import PlanStatus, expected_effects, load_domain, plan
from nesy_maniskill.policies.base import Decision, Policy, held_after, unlocated
from nesy_maniskill.policies.registry import register_policy
from nesy_maniskill.policies.symbols import certain_stacking_state
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import (
    GroundAtom,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.fusion import discount, fuse
from nesy_maniskill.symbolic.uncertainty import AtomSubset, state_uncertainty


@dataclass(frozen=True)
class NesyConfig:
    """Settings of the NeSy policy family. The values here are the paper's loop (tau 0.7,
    no memory), which unit tests pin; ``policies/nesy.yaml`` holds the tuned settings every
    shipped protocol runs (belief memory 0.5 at tau 0.73, six information actions at most: eval/tuning_nesy.yaml)."""

    tau_plan: float = 0.7
    info_gathering: bool = True
    max_retries: int = 3  # information actions in a row before committing anyway
    monitor: bool = True  # re-perceive, check expected effects and replan every step
    flip_checks: int = 8  # uncertain atoms tested for "would flipping change the plan"
    look_cost: float = 1.0
    push_cost: float = 2.0
    occluded_below: float = 0.5  # visibility under which push_obstacle is considered
    planner_timeout_s: float = 1.0
    belief_memory: float = 0.0  # 0: plan on each perception alone; (0, 1): carry the belief over
    effect_confidence: float = 0.9  # p given to a succeeded action's expected effects

    def __post_init__(self) -> None:
        if not 0.5 <= self.tau_plan < 1.0:
            raise ValueError(f"tau_plan must lie in [0.5, 1), got {self.tau_plan}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")
        if self.look_cost <= 0 or self.push_cost <= 0:
            raise ValueError("information action costs must be positive")
        if not 0.0 <= self.belief_memory < 1.0:
            raise ValueError(f"belief_memory must lie in [0, 1), got {self.belief_memory}")
        if not 0.5 < self.effect_confidence < 1.0:
            raise ValueError(f"effect_confidence must lie in (0.5, 1), got {self.effect_confidence}")


def _entropy(p: float) -> float:
    p = min(max(p, 1e-9), 1 - 1e-9)
    return float(-(p * np.log2(p) + (1 - p) * np.log2(1 - p)))


@register_policy("nesy")
class NesyPolicy(Policy):
    """``nesy``: uncertainty-aware planning with information gathering."""

    def __init__(self, config: NesyConfig | None = None, **settings) -> None:
        self.config = replace(config or NesyConfig(), **settings)
        self.objects: tuple[str, ...] = ()
        self.goal: tuple[GroundAtom, ...] = ()

    # ------------------------------------------------------------------ episode
    def reset(self, objects: tuple[str, ...], goal: tuple[GroundAtom, ...], seed: int) -> None:
        load_domain()  # parse the PDDL domain now, not inside the first timed decision
        self.objects, self.goal = tuple(objects), tuple(goal)
        self.holding: str | None = None
        self.retries = 0
        self.looks: dict[str, int] = {}
        self.expected: tuple[frozenset[GroundAtom], frozenset[GroundAtom]] | None = None
        self.u_before_info: float | None = None
        self.carried: ProbabilisticSymbolicState | None = None

    def _carry_over(self, observation: ProbabilisticSymbolicState, last: ActionOutcome | None) -> ProbabilisticSymbolicState:
        """The carried belief predicted through ``last`` and fused with ``observation``.

        Perceptions are treated as independent evidence (:func:`fuse`); discounting the
        carried belief by ``belief_memory`` bounds how much past perceptions can outweigh a
        new one. Object estimates are always the newest perception's: objects move.
        """
        previous, self.carried = self.carried, observation
        if previous is None or previous.objects != observation.objects:
            return observation
        cfg = self.config
        probs = {rel: np.array(p) for rel, p in discount(previous, cfg.belief_memory).probs.items()}
        if last is not None and last.success and not last.action.kind.informative and self.expected is not None:
            add, delete = self.expected
            for atoms, p in ((add, cfg.effect_confidence), (delete, 1.0 - cfg.effect_confidence)):
                for atom in atoms:
                    if atom.relation in probs and all(x in observation.objects for x in atom.args):
                        probs[atom.relation][tuple(observation.index(x) for x in atom.args)] = p
        self.carried = observation.with_probs(fuse(observation.with_probs(probs), observation).probs)
        return self.carried

    def _track(self, last: ActionOutcome | None) -> str | None:
        """Update what the gripper holds from the last outcome; say what went wrong, if anything."""
        if last is None:
            return None
        kind = last.action.kind
        self.holding = held_after(self.holding, last)
        if kind.informative:
            self.retries += 1
        else:
            self.retries = 0
        return None if last.success else f"{last.action} failed ({last.failure})"

    def _monitor(self, belief: ProbabilisticSymbolicState) -> str | None:
        """Compare the last action's expected effects with what is now believed."""
        if self.expected is None:
            return None
        add, delete = self.expected
        self.expected = None
        wrong = [a for a in add if a.relation is Relation.ON and belief.prob(a) < 0.5]
        wrong += [a for a in delete if a.relation is Relation.ON and belief.prob(a) > 0.5]
        return f"expected effects not observed: {sorted(map(str, wrong))}" if wrong else None

    # ------------------------------------------------------------------ deciding
    def act(self, belief: ProbabilisticSymbolicState, last: ActionOutcome | None = None) -> Decision:
        t0 = time.perf_counter()
        cfg = self.config
        if cfg.belief_memory > 0:
            belief = self._carry_over(belief, last)
        notes = [n for n in (self._track(last), self._monitor(belief) if cfg.monitor else None) if n]
        u_on = state_uncertainty(belief, AtomSubset.of_relations(Relation.ON))
        info: dict = {"U_on": u_on}
        if last is not None and last.action.kind.informative and self.u_before_info is not None:
            info.update(U_before_info=self.u_before_info, U_after_info=u_on)
        state = certain_stacking_state(belief, cfg.tau_plan, self.holding)
        result = plan(state, self.goal, self.holding, timeout_s=cfg.planner_timeout_s)
        planned = result.plan
        info.update(plan=[str(a) for a in result.plan], plan_status=str(result.status))

        if cfg.info_gathering and self.retries < cfg.max_retries:
            critical = self._critical(belief, state, result.plan)
            if critical:
                choice = self._best_information_action(belief, critical)
                if choice is not None:
                    action, value = choice
                    self.u_before_info = u_on
                    info.update(critical=[str(a) for a in critical], voi_per_cost=value)
                    why = f"critical uncertain atoms {sorted(map(str, critical))[:4]}; {action} has best VOI/cost {value:.2f}"
                    return self._decide(action, "; ".join([*notes, why]), t0, u_on, info, planned)

        if result.status is not PlanStatus.SOLVED:
            return self._decide(None, "; ".join([*notes, f"no plan: {result.reason}"]), t0, u_on, info, planned)
        if not result.plan and self.holding is not None:
            # The goal holds, but success also needs an empty hand (e.g. Clear(A) reached by
            # lifting what covered A): put the held object down on the table.
            action = SymbolicAction(ActionKind.PLACE, (self.holding, TABLE))
            self.expected = expected_effects(action, state, self.holding)
            return self._decide(action, "; ".join([*notes, "goal holds; emptying the hand"]), t0, u_on, info, planned)
        if not result.plan:
            return self._decide(None, "; ".join([*notes, "goal holds in the certain state"]), t0, u_on, info, planned)
        action = result.plan[0]
        missing = unlocated(belief, action)
        if missing:
            why = f"the plan's next action {action} needs objects the perception has not located: {list(missing)}"
            # Belief memory may know where a lost object stands without knowing where it
            # is: its atoms need not be uncertain for the search to be worth a look.
            looks = self._proxy_looks(belief, 1.0) if cfg.info_gathering and self.retries < cfg.max_retries else []
            if looks:
                look, _ = self._take(looks)
                self.u_before_info = u_on
                return self._decide(look, "; ".join([*notes, why, f"{look}: its wrist view may show them"]), t0, u_on,
                                    info, planned)
            return self._decide(None, "; ".join([*notes, why]), t0, u_on, info, planned)
        self.expected = expected_effects(action, state, self.holding)
        return self._decide(action, "; ".join([*notes, f"first of a {len(result.plan)}-step optimal plan"]), t0, u_on,
                            info, planned)

    def _decide(self, action, reason, t0, u, info, planned: tuple[SymbolicAction, ...] = ()) -> Decision:
        return Decision(action, reason, (time.perf_counter() - t0) * 1e3, u, info, planned)

    def _critical(
        self, belief: ProbabilisticSymbolicState, state: SymbolicState, planned: tuple[SymbolicAction, ...]
    ) -> list[GroundAtom]:
        """Uncertain On/Clear atoms that the goal or the plan depends on."""
        tau = self.config.tau_plan
        uncertain = [
            a for a in belief.uncertain(tau)
            if a.relation in (Relation.ON, Relation.CLEAR) and self.holding not in a.args
        ]
        if not uncertain:
            return []
        goal_objs = {x for a in self.goal for x in a.args}
        plan_objs = {x for act in planned for x in act.args}
        critical = [a for a in uncertain if set(a.args) & (goal_objs | plan_objs)]
        rest = sorted((a for a in uncertain if a not in critical), key=lambda a: -_entropy(belief.prob(a)))
        first = planned[0] if planned else None
        for atom in rest[: self.config.flip_checks]:
            if atom.relation is not Relation.ON:
                continue
            flipped = self._flip(state, atom)
            if flipped is None:
                continue
            alt = plan(flipped, self.goal, self.holding, timeout_s=self.config.planner_timeout_s)
            if (alt.plan[0] if alt.plan else None) != first:
                critical.append(atom)
        return critical

    @staticmethod
    def _flip(state: SymbolicState, atom: GroundAtom) -> SymbolicState | None:
        """The state with ``atom`` toggled, or None if that would be physically inconsistent."""
        if atom in state:
            return SymbolicState(state.objects, state.atoms - {atom})
        x, y = atom.args
        if any(a.args[0] == x or a.args[1] == y for a in state.atoms if a.relation is Relation.ON):
            return None
        return SymbolicState(state.objects, state.atoms | {atom})

    def _best_information_action(
        self, belief: ProbabilisticSymbolicState, critical: list[GroundAtom]
    ) -> tuple[SymbolicAction, float] | None:
        value: dict[str, float] = {}
        for atom in critical:
            for x in atom.args:
                value[x] = value.get(x, 0.0) + _entropy(belief.prob(atom))
        candidates = [c for x, v in value.items() for c in self._candidates(belief, x, v)]
        return self._take(candidates) if candidates else None

    def _take(self, candidates: list[tuple[SymbolicAction, float]]) -> tuple[SymbolicAction, float]:
        """The candidate of highest value per cost (the first of equals), counted as a
        look at its target."""
        best = max(candidates, key=lambda c: c[1])
        target = best[0].args[-1]
        self.looks[target] = self.looks.get(target, 0) + 1
        return best

    def _proxy_looks(self, belief: ProbabilisticSymbolicState, v: float) -> list[tuple[SymbolicAction, float]]:
        """Looks for an object the perception did not find (``v`` bits at stake): no view
        can be aimed at it, so look closer at the located ones, whose wrist views may show
        it (fewer looks first), at half a direct look's value per cost."""
        cfg = self.config
        return [(SymbolicAction(ActionKind.LOOK_CLOSER, (o,)), v * 0.5 / (1 + self.looks.get(o, 0)) / cfg.look_cost)
                for o in belief.estimates if o != self.holding and self.looks.get(o, 0) < cfg.max_retries]

    def _candidates(self, belief: ProbabilisticSymbolicState, x: str, v: float) -> list[tuple[SymbolicAction, float]]:
        """Information actions about ``x`` (``v`` bits of critical uncertainty), with their value per cost."""
        cfg = self.config
        look = SymbolicAction(ActionKind.LOOK_CLOSER, (x,))
        if unlocated(belief, look):
            return self._proxy_looks(belief, v)
        if self.looks.get(x, 0) >= cfg.max_retries:
            return []
        vis = belief.estimates[x].visibility if x in belief.estimates else 1.0
        candidates = [(look, v * (0.5 + 0.5 * vis) / cfg.look_cost)]
        if vis >= cfg.occluded_below:
            return candidates
        close = np.asarray(belief.probs[Relation.CLOSE_TO])
        on = np.asarray(belief.probs[Relation.ON])
        goal_objs = {y for a in self.goal for y in a.args}
        i = belief.index(x)
        for o in belief.objects:
            j = belief.index(o)
            push = SymbolicAction(ActionKind.PUSH_OBSTACLE, (o, x))
            pushable = o not in goal_objs and o != self.holding and on[:, j].max(initial=0) < 0.5 and on[j].max(initial=0) < 0.5
            if o != x and pushable and close[i, j] > 0.5 and not unlocated(belief, push):
                candidates.append((push, v * (1.0 - vis) * 2 / cfg.push_cost))
        return candidates


@register_policy("nesy-noinfo")
class NoInfoPolicy(NesyPolicy):
    """``nesy-noinfo``: the same loop without information gathering (the ablation)."""

    def __init__(self, config: NesyConfig | None = None, **settings) -> None:
        super().__init__(config, **{**settings, "info_gathering": False})


@register_policy("nesy-paper")
class PaperLoopPolicy(NesyPolicy):
    """``nesy-paper``: the paper's loop, which plans on each perception alone.

    Belief memory won the tuning runs (eval/tuning_nesy.yaml) and is the family's default
    in policies/nesy.yaml; this keeps the memory-less loop the paper describes, to compare."""

    def __init__(self, config: NesyConfig | None = None, **settings) -> None:
        super().__init__(config, **{**settings, "belief_memory": 0.0})


@register_policy("symbolic-threshold")
class ThresholdPolicy(NesyPolicy):
    """``symbolic-threshold``: symbols thresholded at 0.5, no uncertainty handling.

    Like NS-CL-style pipelines it trusts one perception: it plans once, executes the plan
    open loop, and replans only when the plan runs out or an action reports failure.
    """

    def __init__(self, config: NesyConfig | None = None, **settings) -> None:
        super().__init__(config, **{**settings, "tau_plan": 0.5, "info_gathering": False, "monitor": False})
        self.queue: list[SymbolicAction] = []

    def reset(self, objects, goal, seed) -> None:
        super().reset(objects, goal, seed)
        self.queue = []

    def act(self, belief, last=None) -> Decision:
        if (last is not None and not last.success) or (self.queue and unlocated(belief, self.queue[0])):
            self.queue = []  # replan: the open-loop plan failed, or its next step has lost its object
        if self.queue:
            self._track(last)
            t0 = time.perf_counter()
            return self._decide(self.queue.pop(0), "next step of the open-loop plan", t0, None, {})
        decision = super().act(belief, last)
        self.queue = list(decision.plan[1:]) if decision.action is not None else []
        return decision


@register_policy("oracle")
class OraclePolicy(NesyPolicy):
    """``oracle``: the NeSy loop on perfect perception (the upper bound)."""

    needs_oracle_perception = True
