"""The policy interface: beliefs in, symbolic actions out.

A policy decides and never executes. The runner perceives, calls :meth:`Policy.act`
with the newest belief and the outcome of the previous action, executes the returned
action through the skills, and repeats. That split lets every policy be tested on
hand-written beliefs, with no simulator.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import GroundAtom, ProbabilisticSymbolicState

if TYPE_CHECKING:
    from nesy_maniskill.perception.sensing import SensorFrame


def held_after(holding: str | None, last: ActionOutcome) -> str | None:
    """What the gripper holds after ``last``: the skill's own report if it gave one,
    otherwise what a successful pick or place implies (a failed pick holds nothing)."""
    kind = last.action.kind
    if "holding" in last.info:
        return last.info["holding"]
    if kind is ActionKind.PICK:
        return last.action.args[0] if last.success else None
    if kind is ActionKind.PLACE and last.success:
        return None
    return holding


REFUSALS = frozenset({"too_wide", "unreachable", "planning_timeout", "no_free_spot"})
"""Skill failures (:class:`~nesy_maniskill.skills.config.Failure`) decided on the estimates
before the arm moves: too wide for the open fingers, no arm configuration reaches it, no
collision-free path found, no free table spot. Unlike a miss or a slip they recur when the
same action runs on the same estimates (the search policies' retries of a ``too_wide`` pick
failed 64 times in 64 at ``noisy-112``; the NeSy family asked up to 20 times in a row for a
pick the motion planner found no path for), so one of them bars the action at once."""

AROUND = frozenset({"unreachable", "planning_timeout", "no_free_spot", "collision"})
"""Failures caused by the objects around the action's own as much as by its own: the arm's
path, the free table space and the arm's collisions depend on every estimated obstacle.
A change of the world (any object picked, placed or pushed) may remove their cause, so it
frees the actions they barred; ``too_wide`` is the object's own estimate and waits for a
renewed one."""

REPEATS = 2
"""How many failures in a row, with no new information between them, bar an action whose
failure is not a :data:`REFUSALS` one (a missed grasp, a slip, a collision): a second try
may meet other physics, a third on the same estimates is a blind retry (the oracle missed
one grasp 14 times running in the realistic run)."""


@dataclass(frozen=True)
class Refusal:
    """An action that failed on the present information, and how."""

    action: SymbolicAction
    failure: str

    def freed_by(self, last: ActionOutcome) -> bool:
        """Whether the successful ``last`` brought what this refusal waits for: new
        information about one of its objects (a closer look at it, or it moved), or, for
        an :data:`AROUND` failure, a changed world (an object picked, placed or pushed)."""
        renewed = set(last.action.args) - {TABLE}
        changed = last.action.kind is not ActionKind.LOOK_CLOSER
        return bool(renewed & set(self.action.args)) or (changed and self.failure in AROUND)


@dataclass(frozen=True)
class Refusals:
    """The refusal rule every planning policy follows: an action refused or unplannable on
    the present estimates (:data:`REFUSALS`), or failed :data:`REPEATS` times in a row, is
    not proposed again until new information about its objects has arrived or, for
    :data:`AROUND` failures, the world around it has changed (:meth:`Refusal.freed_by`).

    ``barred`` are the refusals in force; ``failed`` the other failures seen once since
    their information was renewed (the next one bars). A policy reads :attr:`actions`."""

    barred: frozenset[Refusal] = frozenset()
    failed: frozenset[Refusal] = frozenset()

    @property
    def actions(self) -> frozenset[SymbolicAction]:
        """The actions a policy must not propose now."""
        return frozenset(r.action for r in self.barred)

    def why(self) -> list[str]:
        """The barred actions with their failures, sorted (for reasons and decision info)."""
        return sorted(f"{r.action} ({r.failure})" for r in self.barred)

    def renewed(self, names: frozenset[str]) -> Refusals:
        """The rule applied to new estimates of ``names`` that came without an action on
        them (e.g. an object the perception had lost, found again): they free what waits
        for new information about them."""
        def kept(refusals: frozenset[Refusal]) -> frozenset[Refusal]:
            return frozenset(r for r in refusals if not names & set(r.action.args))

        return Refusals(kept(self.barred), kept(self.failed))

    def after(self, last: ActionOutcome | None) -> Refusals:
        """The rule applied to ``last``: a success frees what it brought new information
        for; a :data:`REFUSALS` failure bars its action, another failure bars it the
        :data:`REPEATS`-th time in a row."""
        if last is None:
            return self
        if last.success:
            return Refusals(frozenset(r for r in self.barred if not r.freed_by(last)),
                            frozenset(r for r in self.failed if not r.freed_by(last)))
        refusal = Refusal(last.action, str(last.failure))
        before = sum(r.action == last.action for r in self.failed) + 1
        if refusal.failure in REFUSALS or before >= REPEATS:
            return Refusals(self.barred | {refusal}, frozenset(r for r in self.failed if r.action != last.action))
        return Refusals(self.barred, self.failed | {refusal})


def unlocated(belief: ProbabilisticSymbolicState, action: SymbolicAction) -> tuple[str, ...]:
    """The objects ``action`` needs a position for that the perception did not give.

    The skills move the arm to the belief's estimates (:attr:`SymbolicAction.located_args`),
    so an action on an object the perception did not see (no estimate) cannot run: the
    runner rejects it as an invalid action. Policies check this before they commit,
    because perception at a realistic resolution misses objects for many frames running,
    and an action on one of them changes nothing. A belief with no estimates at all is a
    symbolic one (as tests and benches build from a :class:`SymbolicState`): it carries no
    positions to check, so it locates everything.
    """
    if not belief.estimates:
        return ()
    return tuple(a for a in action.located_args if a not in belief.estimates)


@dataclass(frozen=True)
class Decision:
    """One decision: the action (``None`` means stop), why, and what it cost to decide.

    ``plan`` is the plan the decision was made from (empty for policies that do not plan
    ahead, and for decisions that reused an earlier plan): it travels with the decision
    so nobody reads it back from the policy afterwards."""

    action: SymbolicAction | None
    reason: str
    plan_ms: float = 0.0
    uncertainty: float | None = None  # state uncertainty U of the belief the decision saw
    info: dict = field(default_factory=dict, compare=False)
    plan: tuple[SymbolicAction, ...] = ()


class Policy(ABC):
    """Base class of every named policy (``nesy``, ``pomcp``, ...)."""

    #: The registered name, set by :func:`~nesy_maniskill.policies.registry.register_policy`.
    name: str = "policy"
    #: True only for upper-bound policies that are handed the oracle translator.
    needs_oracle_perception: bool = False
    #: The translator a baseline's method includes (its perception is part of what is
    #: compared, e.g. ``ltn``); ``None``: the protocol's translator. The runner honours it.
    translator: ClassVar[str | None] = None
    #: Whether the perceiver refines this policy's beliefs with the atom MRF; baselines
    #: that plan on their own translator's state as it is set it False.
    refine_with_mrf: ClassVar[bool] = True
    #: Whether the policy acts from pixels: the runner then hands it each percept's
    #: sensor frame through :meth:`see` before :meth:`act` (e.g. ``end-to-end``).
    reads_frames: ClassVar[bool] = False

    @abstractmethod
    def reset(self, objects: tuple[str, ...], goal: tuple[GroundAtom, ...], seed: int) -> None:
        """Start an episode over ``objects`` with the conjunctive ``goal``. ``seed`` is the
        episode's seed (the runner passes the spec's): a stochastic policy starts its random
        streams from it (and its own config's seed), so the same episode decides the same in
        any process whatever ran before, and different episodes draw different streams."""

    @abstractmethod
    def act(
        self, belief: ProbabilisticSymbolicState, last: ActionOutcome | None = None
    ) -> Decision:
        """Choose the next action from the current belief and the last action's outcome."""

    def see(self, frame: SensorFrame) -> None:
        """Take the sensor frame the next :meth:`act` decides on; called by the runner
        before every :meth:`act` of a policy with :attr:`reads_frames` (the percept's
        ``SensorFrame``: images, calibration, catalogue, never privileged data)."""
        raise NotImplementedError(f"policy {self.name!r} does not read frames (reads_frames is False)")
