"""Carrying a moved object's pose between views: :class:`Tracker`.

A skill that moves an object knows where it aimed to leave it: the placement's target,
the push's end (:class:`~nesy_maniskill.symbolic.actions.Moved`, filled by the skills
without reading the simulator), with the covariance of the skill's execution error. A
view alone forgets that: an object covered by what was stacked on it has no estimate at
the next perception, and one half seen has a wide one. The tracker carries the report
until a view says otherwise, and is the same for every policy because it sits below them
(the runner applies it to every perception before a policy sees the belief).

After a move the object's estimate is the commanded pose with its covariance. At each
later perception:

* the view has an estimate of the object that is consistent with the report (their
  squared Mahalanobis distance, :func:`~nesy_maniskill.symbolic.fusion.estimate_distance2`,
  within the chi-square gate): the two are fused by precision
  (:func:`~nesy_maniskill.symbolic.fusion.fuse_estimates`);
* the view disagrees beyond the gate, or states no covariance to weigh it by: the view
  wins and the report is dropped (the object fell, was knocked, or the skill missed);
* the view has no estimate of it (hidden): the carried estimate stands, at visibility 0
  (the newest view saw none of it).

Each view is fused with the skill's report, not with the previous fused estimate: the
scene camera's views of a scene at rest are not independent (the same occlusions,
segmentation and fit errors recur), so fusing each into the last would count the camera
again at every look until it outweighed the skill. Objects no skill moved, or whose
report was dropped, are as the newest view says, and so is the held object: a pick
reports the object moved to no stated place (it is in the hand), which drops its report.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from nesy_maniskill.symbolic.actions import Moved
from nesy_maniskill.symbolic.atoms import ObjectEstimate, ProbabilisticSymbolicState
from nesy_maniskill.symbolic.fusion import estimate_distance2, fuse_estimates

CHI2_99_4D = 13.276704135987622
"""The 99 % quantile of the chi-square distribution with 4 degrees of freedom: a view
whose squared Mahalanobis distance from the report is above it disagrees with it."""


@dataclass(frozen=True)
class Track:
    """One moved object: the skill's report (``commanded``, fused with every view once)
    and the estimate carried now (``estimate``, what stands while no view sees it)."""

    commanded: ObjectEstimate
    estimate: ObjectEstimate


@dataclass(frozen=True)
class Tracker:
    """The reports carried between perceptions (see module doc); ``gate`` is the largest
    squared Mahalanobis distance at which a view still agrees with a report."""

    tracks: Mapping[str, Track] = field(default_factory=dict)
    gate: float = CHI2_99_4D

    def __post_init__(self) -> None:
        if not self.gate > 0:
            raise ValueError(f"the gate must be positive, got {self.gate}")

    def moved(self, moved: Moved | None) -> Tracker:
        """The tracker after a skill: ``moved`` (``SkillResult.moved``) replaces the
        object's report with where the skill left it, or drops it where the skill
        states no resting pose (in the hand, or a motion failed on the way)."""
        if moved is None:
            return self
        tracks = {n: t for n, t in self.tracks.items() if n != moved.name}
        if moved.resting is not None:
            tracks[moved.name] = Track(moved.resting, moved.resting)
        return replace(self, tracks=tracks)

    def perceived(self, belief: ProbabilisticSymbolicState) -> tuple[Tracker, ProbabilisticSymbolicState]:
        """The tracker after a perception whose belief is ``belief`` (what perception says
        now, from its views alone), and that belief with the carried estimates in it; its
        probabilities are the perception's."""
        if not self.tracks:
            return self, belief
        estimates = dict(belief.estimates)
        tracks: dict[str, Track] = {}
        for name, track in self.tracks.items():
            view = estimates.get(name)
            if view is None:
                carried = replace(track.estimate, visibility=0.0)
                estimates[name] = carried
                tracks[name] = Track(track.commanded, carried)
                continue
            d2 = estimate_distance2(track.commanded, view)
            if d2 is not None and d2 <= self.gate:
                fused = fuse_estimates(track.commanded, view)
                estimates[name] = fused
                tracks[name] = Track(track.commanded, fused)
        return replace(self, tracks=tracks), replace(belief, estimates=estimates)
