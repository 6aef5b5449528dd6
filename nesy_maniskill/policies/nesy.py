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
   expected effects against the new belief and replans (every decision replans).

Three rules keep the loop from acting blind:

* **no blind retries** (:class:`~nesy_maniskill.policies.base.Refusals`): an action the
  skills refused or could not plan on the present estimates, or that failed twice in a
  row, is left out of every plan until new information about its objects has arrived or
  the world around it has changed; the planner then finds another order or support. When
  no plan avoids it, the policy puts down what it holds (a changed world, a new grasp),
  else looks closer at its objects (renewing their estimates), else stops and says so;
* **check before stopping**: a stop needs every goal atom at ``p >= tau_stop``; below it
  the policy looks at the goal's objects first (within the information budget), and every
  stop records the goal's probabilities it stopped on (``info["goal_p"]``);
* **search before giving up**: an action on an object the perception has not located
  cannot run (the skills need its position), so the policy searches for it
  (:func:`~nesy_maniskill.policies.lost_objects.search_plan`: looks at what could hide
  it, pushes where a look cannot see), at most ``search_actions`` information actions
  while it stays lost, and stops with "search exhausted" only when that search is.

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

from nesy_maniskill.planning import PlanResult, PlanStatus, expected_effects, load_domain, plan
from nesy_maniskill.policies.base import Decision, Policy, Refusals, held_after, unlocated
from nesy_maniskill.policies.lost_objects import LastSeen, search_plan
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
    planner_expansions: int = 200_000  # A* node budget per planning call (no clock: deterministic)
    belief_memory: float = 0.0  # 0: plan on each perception alone; (0, 1): carry the belief over
    effect_confidence: float = 0.9  # p given to a succeeded action's expected effects
    tau_stop: float = 0.9  # every goal atom needs p >= tau_stop before a stop; below it, look first
    search_actions: int = 6  # information actions one search for a lost object may take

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
        if not 0.5 <= self.tau_stop <= 1.0:
            raise ValueError(f"tau_stop must lie in [0.5, 1], got {self.tau_stop}")
        if self.search_actions < 0 or self.planner_expansions < 1:
            raise ValueError("search_actions must be >= 0 and planner_expansions >= 1")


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
        self.refusals = Refusals()
        self.put_down_for: set[SymbolicAction] = set()  # refused actions a put-down was tried for
        self.last_seen: dict[str, LastSeen] = {}
        self.searched: dict[str, list[SymbolicAction]] = {}  # lost object -> information actions since
        self.was_lost: frozenset[str] = frozenset()  # the objects lost at the previous decision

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
        """Update what the gripper holds and what is refused from the last outcome; say
        what went wrong, if anything."""
        if last is None:
            return None
        kind = last.action.kind
        self.holding = held_after(self.holding, last)
        self.refusals = self.refusals.after(last)
        if kind.informative:
            self.retries += 1
        else:
            self.retries = 0
        return None if last.success else f"{last.action} failed ({last.failure})"

    def _remember(self, belief: ProbabilisticSymbolicState) -> None:
        """Keep what each located object looked like, for a search should it be lost; a
        lost object found again ends its search, and its new estimate is new information
        (it frees what was refused on the old one)."""
        for name in belief.estimates:
            if name in belief.objects:
                self.last_seen[name] = LastSeen.of(belief, name)
                self.searched.pop(name, None)
        lost = frozenset(self._lost(belief))
        self.refusals = self.refusals.renewed(self.was_lost - lost - {self.holding})
        self.was_lost = lost

    def _lost(self, belief: ProbabilisticSymbolicState) -> list[str]:
        """The objects the perception has not located (the held one excepted)."""
        if not belief.estimates:
            return []
        return [o for o in belief.objects if o not in belief.estimates and o != self.holding]

    def _monitor(self, belief: ProbabilisticSymbolicState) -> str | None:
        """Compare the last action's expected effects with what is now believed."""
        if self.expected is None:
            return None
        add, delete = self.expected
        self.expected = None
        wrong = [a for a in add if a.relation is Relation.ON and belief.prob(a) < 0.5]
        wrong += [a for a in delete if a.relation is Relation.ON and belief.prob(a) > 0.5]
        return f"expected effects not observed: {sorted(map(str, wrong))}" if wrong else None

    def _plan(self, state: SymbolicState) -> PlanResult:
        """The optimal plan from ``state`` that avoids every refused action."""
        return plan(state, self.goal, self.holding, barred=self.refusals.actions, timeout_s=None,
                    max_expansions=self.config.planner_expansions)

    # ------------------------------------------------------------------ deciding
    def act(self, belief: ProbabilisticSymbolicState, last: ActionOutcome | None = None) -> Decision:
        t0 = time.perf_counter()
        cfg = self.config
        if cfg.belief_memory > 0:
            belief = self._carry_over(belief, last)
        notes = [n for n in (self._track(last), self._monitor(belief) if cfg.monitor else None) if n]
        self._remember(belief)
        u_on = state_uncertainty(belief, AtomSubset.of_relations(Relation.ON))
        info: dict = {"U_on": u_on}
        if last is not None and last.action.kind.informative and self.u_before_info is not None:
            info.update(U_before_info=self.u_before_info, U_after_info=u_on)
        if self.refusals.barred:
            info["refused"] = self.refusals.why()
        state = certain_stacking_state(belief, cfg.tau_plan, self.holding)
        result = self._plan(state)
        planned = result.plan
        info.update(plan=[str(a) for a in result.plan], plan_status=str(result.status))

        def decide(action: SymbolicAction | None, why: str) -> Decision:
            return self._decide(action, "; ".join([*notes, why]), t0, u_on, info, planned, belief)

        if cfg.info_gathering and self.retries < cfg.max_retries:
            critical = self._critical(belief, state, result.plan)
            if critical:
                choice = self._best_information_action(belief, critical)
                if choice is not None:
                    action, value = choice
                    info.update(critical=[str(a) for a in critical], voi_per_cost=value)
                    return decide(action, f"critical uncertain atoms {sorted(map(str, critical))[:4]}; "
                                          f"{action} has best VOI/cost {value:.2f}")

        if result.status is not PlanStatus.SOLVED:
            if result.status is PlanStatus.UNSOLVABLE and self.refusals.barred:
                return self._recover(belief, state, decide, info, f"no plan avoids the refused {self.refusals.why()}")
            return decide(None, f"no plan: {result.reason}")
        if not result.plan and self.holding is not None:
            # The goal holds, but success also needs an empty hand (e.g. Clear(A) reached by
            # lifting what covered A): put the held object down on the table.
            action = SymbolicAction(ActionKind.PLACE, (self.holding, TABLE))
            if action in self.refusals.actions:
                return self._recover(belief, state, decide, info, f"goal holds, but {action} is refused")
            self.expected = expected_effects(action, state, self.holding)
            return decide(action, "goal holds; emptying the hand")
        if not result.plan:
            return self._stop_or_look(belief, decide)
        action = result.plan[0]
        missing = unlocated(belief, action)
        if missing:
            return self._search(belief, decide, info, missing[0],
                                f"the plan's next action {action} needs objects the perception has not located: "
                                f"{list(missing)}")
        self.expected = expected_effects(action, state, self.holding)
        return decide(action, f"first of a {len(result.plan)}-step optimal plan")

    def _decide(self, action, reason, t0, u, info, planned: tuple[SymbolicAction, ...] = (),
                belief: ProbabilisticSymbolicState | None = None) -> Decision:
        """The decision; an information action counts as a step of every search under way
        (it may show any lost object), a stop records the goal's probabilities it stopped on."""
        if belief is not None and action is not None and action.kind.informative:
            self.u_before_info = info["U_on"]
            for lost in self._lost(belief):
                self.searched.setdefault(lost, []).append(action)
        if belief is not None and action is None:
            info["goal_p"] = {str(a): round(belief.prob(a), 4) for a in self.goal}
        return Decision(action, reason, (time.perf_counter() - t0) * 1e3, u, info, planned)

    def _stop_or_look(self, belief: ProbabilisticSymbolicState, decide) -> Decision:
        """The goal holds in the certain state: stop if every goal atom holds with
        ``p >= tau_stop``, else look at the weakest ones' objects first while the
        information budget allows (stopping anyway, and saying so, when it does not)."""
        cfg = self.config
        weak = [a for a in self.goal if belief.prob(a) < cfg.tau_stop]
        if not weak:
            return decide(None, "goal holds in the certain state")
        below = f"goal atoms below tau_stop {cfg.tau_stop}: " + ", ".join(
            f"{a} {belief.prob(a):.2f}" for a in sorted(weak, key=str))
        if cfg.info_gathering and self.retries < cfg.max_retries:
            choice = self._best_information_action(belief, weak)
            if choice is not None:
                return decide(choice[0], f"goal holds in the certain state, but {below}; {choice[0]} first")
        why = "information gathering is off" if not cfg.info_gathering else "no information action left"
        return decide(None, f"goal holds in the certain state; {below} ({why})")

    def _recover(self, belief: ProbabilisticSymbolicState, state: SymbolicState, decide, info: dict,
                 why: str) -> Decision:
        """No plan avoids the refused actions: bring what frees them, cheapest first.

        Putting the held object down changes the world (and the next pick grasps anew),
        which frees what a failure around the arm barred (once per refused action: a
        second time would be a loop); a closer look at a refused action's object renews
        its estimate, which frees the rest (within the looks per object), and so does
        finding one the perception has lost (its search). With none left, stop and say
        which actions were refused."""
        cfg = self.config
        if self.holding is not None:
            down = SymbolicAction(ActionKind.PLACE, (self.holding, TABLE))
            freed = {r.action for r in self.refusals.barred if r.freed_by(ActionOutcome(down, True))}
            if down not in self.refusals.actions and freed - self.put_down_for:
                self.put_down_for |= freed
                self.expected = expected_effects(down, state, self.holding)
                return decide(down, f"{why}; putting {self.holding} down changes the world around them")
        if cfg.info_gathering:
            targets = sorted({x for r in self.refusals.barred for x in r.action.located_args} - {self.holding})
            looks = [SymbolicAction(ActionKind.LOOK_CLOSER, (x,)) for x in targets]
            looks = [a for a in looks if a not in self.refusals.actions and not unlocated(belief, a)
                     and self.looks.get(a.args[0], 0) < cfg.max_retries]
            if looks:
                look = min(looks, key=lambda a: (self.looks.get(a.args[0], 0), a.args[0]))
                self.looks[look.args[0]] = self.looks.get(look.args[0], 0) + 1
                return decide(look, f"{why}; {look} renews the estimate they were refused on")
            lost = [x for x in targets if x in self._lost(belief) and self._search_step(belief, x) is not None]
            if lost:  # found again, it comes with a new estimate
                return self._search(belief, decide, info, lost[0], f"{why}; {lost[0]} is lost")
        return decide(None, f"{why}; nothing left that could free them")

    def _search(self, belief: ProbabilisticSymbolicState, decide, info: dict, lost: str, why: str) -> Decision:
        """Search for ``lost`` (:func:`search_plan`), one action per decision, none twice,
        at most ``search_actions`` while it stays lost; stop when it is exhausted."""
        cfg = self.config
        done = self.searched.get(lost, [])
        step = self._search_step(belief, lost) if cfg.info_gathering else None
        info["search"] = {"lost": lost, "done": [str(a) for a in done]}
        if step is not None:
            if step.kind is ActionKind.LOOK_CLOSER:
                self.looks[step.args[0]] = self.looks.get(step.args[0], 0) + 1
            return decide(step, f"{why}; searching for {lost} ({len(done) + 1} of at most "
                                f"{cfg.search_actions}): {step}")
        if not cfg.info_gathering:
            return decide(None, f"{why} (information gathering is off: no search)")
        return decide(None, f"{why}; search exhausted: {lost} not found after {[str(a) for a in done]}")

    def _search_step(self, belief: ProbabilisticSymbolicState, lost: str) -> SymbolicAction | None:
        """The next action of the search for ``lost`` not taken while it was lost, nor
        refused; None when the search is exhausted."""
        done = self.searched.get(lost, [])
        if len(done) >= self.config.search_actions:
            return None
        unpushable = frozenset(x for a in self.goal for x in a.args)
        steps = search_plan(belief, lost, self.last_seen.get(lost), self.holding, unpushable)
        return next((a for a in steps if a not in done and a not in self.refusals.actions), None)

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
            alt = self._plan(flipped)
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
        candidates = [c for x, v in value.items() for c in self._candidates(belief, x, v)
                      if c[0] not in self.refusals.actions]
        return self._take(candidates) if candidates else None

    def _take(self, candidates: list[tuple[SymbolicAction, float]]) -> tuple[SymbolicAction, float]:
        """The candidate of highest value per cost (the first of equals), counted as a
        look at its target."""
        best = max(candidates, key=lambda c: c[1])
        target = best[0].args[-1]
        self.looks[target] = self.looks.get(target, 0) + 1
        return best

    def _candidates(self, belief: ProbabilisticSymbolicState, x: str, v: float) -> list[tuple[SymbolicAction, float]]:
        """Information actions about ``x`` (``v`` bits of critical uncertainty), with their
        value per cost. No view can be aimed at an unlocated ``x``: its search's next step
        stands in, at half a direct action's value."""
        cfg = self.config
        look = SymbolicAction(ActionKind.LOOK_CLOSER, (x,))
        if unlocated(belief, look):
            step = self._search_step(belief, x)
            if step is None:
                return []
            cost = cfg.look_cost if step.kind is ActionKind.LOOK_CLOSER else cfg.push_cost
            return [(step, v * 0.5 / cost)]
        if self.looks.get(x, 0) >= cfg.max_retries:
            return []
        vis = belief.estimates[x].visibility if x in belief.estimates else 1.0
        candidates = [(look, v * (0.5 + 0.5 * vis) / cfg.look_cost)]
        if vis >= cfg.occluded_below or self.holding is not None:  # a full hand cannot push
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
            self._remember(belief)
            t0 = time.perf_counter()
            return self._decide(self.queue.pop(0), "next step of the open-loop plan", t0, None, {})
        decision = super().act(belief, last)
        self.queue = list(decision.plan[1:]) if decision.action is not None else []
        return decision


@register_policy("oracle")
class OraclePolicy(NesyPolicy):
    """``oracle``: the NeSy loop on perfect perception (the upper bound)."""

    needs_oracle_perception = True
