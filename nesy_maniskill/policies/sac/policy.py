"""``sac``: the trained discrete SAC actor as a project policy.

It sees what ``nesy`` and ``pomcp`` see: the runner's newest belief (from the protocol's
translator) and the last skill outcome, from which it tracks the hand as they do
(:func:`~nesy_maniskill.policies.base.held_after`). Each decision flattens the belief with
:mod:`.features` exactly as the model environment did in training, masks the actions the
task's structure rules out, and takes the actor's most probable action (the
deterministic policy SAC is evaluated with; ``greedy: false`` samples instead).

**Stopping**, as in training: the policy stops when its belief says the goal holds
(every goal atom at least ``stop_at``, hand empty: :func:`~.features.believed_goal`), or
when the actor chooses the table's stop action. The reason names which.

No simulator and no planner: the policy is the network and the checkpoint's weights.
torch is imported when a policy is built, so registering ``sac`` costs nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from nesy_maniskill.policies.base import Decision, Policy, Refusals, held_after, unlocated
from nesy_maniskill.policies.registry import register_policy
from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.seeding import derive_seed
from nesy_maniskill.symbolic.actions import ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import GroundAtom, ProbabilisticSymbolicState, Relation
from nesy_maniskill.symbolic.uncertainty import AtomSubset, state_uncertainty

CHECKPOINT = Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "sac.pt"


@dataclass(frozen=True)
class SACPolicyConfig:
    """``policies/sac.yaml``: ``checkpoint`` (empty: the shipped ``assets/checkpoints/sac.pt``),
    ``stop_at`` (the believed-goal stop, as in training), ``greedy`` (argmax, else sample),
    ``seed`` (mixed with each episode's seed into the sampling stream)."""

    checkpoint: str = ""
    stop_at: float = 0.9
    greedy: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "checkpoint", str(self.checkpoint))
        if not 0 < self.stop_at <= 1:
            raise ValueError(f"stop_at must lie in (0, 1], got {self.stop_at}")
        if not isinstance(self.greedy, bool):
            raise ValueError(f"greedy must be True or False, got {self.greedy!r}")


@register_policy("sac")
class SACPolicy(Policy):
    """Discrete SAC (Christodoulou 2019) trained on the stacking POMDP's model (package doc)."""

    config_type = SACPolicyConfig

    def __init__(self, config: SACPolicyConfig | None = None, **settings) -> None:
        import torch

        from nesy_maniskill.policies.sac.training import load_checkpoint

        self.torch = torch
        self.config = replace(config or SACPolicyConfig(), **settings)
        path = Path(self.config.checkpoint) if self.config.checkpoint else CHECKPOINT
        if not path.is_file():
            raise FileNotFoundError(f"sac checkpoint {path} does not exist; train one with "
                                    f"`nesy-maniskill train --model sac --out PATH` and pass checkpoint=PATH")
        self.actor, self.train_config, self.metadata = load_checkpoint(path)
        self.slots: tuple[str, ...] | None = None

    def reset(self, objects: tuple[str, ...], goal: tuple[GroundAtom, ...], seed: int) -> None:
        self.slots = F.slot_order(objects, goal)
        g = F.Goal.of(self.slots, goal)
        self.goal_below, self.goal_clear = g.below[None], g.clear[None]
        self.goal_objects = F.goal_objects(self.goal_below, self.goal_clear)
        self.holding: str | None = None
        self.refused = Refusals()
        self.generator = self.torch.Generator().manual_seed(derive_seed(seed, self.config.seed, "sample"))

    def act(self, belief: ProbabilisticSymbolicState, last: ActionOutcome | None = None) -> Decision:
        if self.slots is None:
            raise RuntimeError("sac: call reset(objects, goal, seed) before act()")
        t0, torch = time.perf_counter(), self.torch
        u_on = state_uncertainty(belief, AtomSubset.of_relations(Relation.ON))
        notes = []
        if last is not None:
            self.holding = held_after(self.holding, last)
            self.refused = self.refused.after(last)
            if not last.success:
                notes.append(f"{last.action} failed ({last.failure})")
        b = F.BeliefArrays.of(belief, self.slots)
        held = np.array([F.EMPTY if self.holding is None else self.slots.index(self.holding)])
        if F.believed_goal(b, self.goal_below, self.goal_clear, held, self.config.stop_at)[0]:
            why = f"believed goal: every goal atom >= stop_at {self.config.stop_at}, hand empty"
            return self._decide(None, notes + [why], t0, u_on, {"stop": "believed_goal"})
        obs = F.flatten(b, self.goal_below, self.goal_clear, held)
        mask = F.valid_actions(b, self.goal_objects, held)
        # as the search policies: nothing on an object perception did not locate, nor
        # what the skills refused on the present estimate (its model env's failures,
        # like theirs, do not depend on the estimate)
        runnable = mask.copy()
        for k in np.flatnonzero(mask[0]):
            a = F.to_symbolic(int(k), self.slots, self.holding)
            if a is not None and (a in self.refused.actions or unlocated(belief, a)):
                runnable[0, k] = False
        mask = runnable if runnable.any() else mask  # nothing runnable known: all stay (tried anyway)
        with torch.no_grad():
            logits = self.actor(torch.from_numpy(obs), torch.from_numpy(mask))[0]
        probs = torch.softmax(logits, -1)
        if self.config.greedy:
            k = int(torch.argmax(logits))
        else:
            k = int(torch.multinomial(probs, 1, generator=self.generator))
        action = F.to_symbolic(k, self.slots, self.holding)
        info = {"p_action": float(probs[k]), "valid_actions": int(mask.sum()),
                "entropy": float(-(probs[mask[0]] * probs[mask[0]].log()).sum())}
        if action is None:
            info["stop"] = "stop_action"
            return self._decide(None, notes + [f"SAC chose stop (p {info['p_action']:.2f})"], t0, u_on, info)
        why = f"SAC: {action} (p {info['p_action']:.2f} of {info['valid_actions']} valid actions)"
        return self._decide(action, notes + [why], t0, u_on, info)

    def _decide(self, action: SymbolicAction | None, notes: list[str], t0: float, u: float,
                info: dict) -> Decision:
        return Decision(action, "; ".join(notes), (time.perf_counter() - t0) * 1e3, u, info)
