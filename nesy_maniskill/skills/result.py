"""What a skill hands back to the runner: :class:`SkillResult`.

A skill's :class:`~nesy_maniskill.symbolic.actions.ActionOutcome` goes to the policy, which
must never see pixels; a view the skill rendered on the way (``look_closer``'s wrist
view) goes to perception. Keeping the two apart in one typed value is what lets the
runner route each to its consumer without images hiding in an ``info`` dict.
"""

from __future__ import annotations

from dataclasses import dataclass

from nesy_maniskill.symbolic.actions import ActionOutcome
from nesy_maniskill.tasks.capture import CameraCapture


@dataclass(frozen=True)
class SkillResult:
    """``outcome`` for the policy; ``capture``: the view the skill rendered for perception
    (the wrist camera at ``look_closer``'s viewpoint), ``None`` for skills that render nothing."""

    outcome: ActionOutcome
    capture: CameraCapture | None = None
