"""What a skill hands back to the runner: :class:`SkillResult`.

A skill's :class:`~nesy_maniskill.symbolic.actions.ActionOutcome` goes to the policy, which
must never see pixels; a view the skill rendered on the way (``look_closer``'s wrist
view) goes to perception, and so does where a skill put the object it moved (its
:class:`~nesy_maniskill.symbolic.actions.Moved`: the commanded resting pose and the
execution covariance, which perception carries until a view says otherwise). Keeping
them apart in one typed value is what lets the runner route each to its consumer without
images or poses hiding in an ``info`` dict.
"""

from __future__ import annotations

from dataclasses import dataclass

from nesy_maniskill.symbolic.actions import ActionOutcome, Moved
from nesy_maniskill.symbolic.atoms import ObjectEstimate
from nesy_maniskill.tasks.capture import CameraCapture


@dataclass(frozen=True)
class SkillResult:
    """``outcome`` for the policy; for perception, ``capture``: the view the skill rendered
    (the wrist camera at ``look_closer``'s viewpoint, or at the object a pick missed),
    ``None`` for skills that render nothing, and ``moved``: the object the skill moved and where it aimed to leave it,
    ``None`` where the arm never started (nothing moved)."""

    outcome: ActionOutcome
    capture: CameraCapture | None = None
    moved: Moved | None = None

    @classmethod
    def moving(cls, outcome: ActionOutcome, obj: str, resting: ObjectEstimate | None = None) -> SkillResult:
        """The result of a skill that handles ``obj``: it moved (to ``resting``, where the
        skill succeeded and states one, else to no stated place) once the arm has moved
        at all; a skill refused before its first step (unreachable, not holding) moved nothing."""
        if resting is not None and not outcome.success:
            raise ValueError(f"{outcome.action} failed ({outcome.failure}) but states a resting pose")
        return cls(outcome, moved=Moved(obj, resting) if outcome.steps > 0 else None)
