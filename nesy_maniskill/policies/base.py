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


REFUSALS = frozenset({"too_wide", "unreachable"})
"""Skill failures (:class:`~nesy_maniskill.skills.config.Failure`) decided on the object's
estimate before the arm moves: too wide for the open fingers, no arm configuration
reaches it. Unlike a miss or a slip they recur when the same action runs on the same
estimate (the search policies' retries of a ``too_wide`` pick failed 64 times in 64 at
``noisy-112``), so a policy that can look closer should do that before trying again."""


def refused_after(refused: frozenset[SymbolicAction], last: ActionOutcome) -> frozenset[SymbolicAction]:
    """``refused`` after ``last``: a :data:`REFUSALS` failure adds its action; a success
    renews the estimates of its objects (a closer look, or the object moved), which frees
    the refused actions on them."""
    if last.success:
        renewed = set(last.action.args) - {TABLE}
        return frozenset(a for a in refused if not renewed & set(a.args))
    return refused | {last.action} if last.failure in REFUSALS else refused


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
