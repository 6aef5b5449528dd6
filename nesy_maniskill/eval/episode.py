"""One evaluation episode: the closed loop of perception, policy and skills.

The runner owns the loop so that policies stay pure deciders: it perceives through
the perceiver, asks the policy for an action, executes it through the skills,
and repeats until the policy stops, the action budget runs out, or the env reports
success. Everything a report needs is returned as plain data in an
:class:`EpisodeResult`; failures are recorded with a reason, never raised.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nesy_maniskill.eval.settings import thaw_settings
from nesy_maniskill.tasks.config import EnvConfig


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines one episode (hashable, so it can key a results store):
    the world it runs in (``env``), the policy and its settings, the translator, the seed
    and the action budget.

    ``task`` is the name results are stored and reported under: the registered task
    itself, a task variant's name (:mod:`nesy_maniskill.tasks.suite`) or ``<task>@<level>``
    (a sensor level of a protocol); ``env.task`` is the registered task the env is made from.
    """

    task: str
    env: EnvConfig
    policy: str
    seed: int
    translator: str = "geometric"
    max_actions: int = 20
    policy_config: tuple[tuple[str, Any], ...] = ()
    translator_config: tuple[tuple[str, Any], ...] = ()

    @property
    def robot(self) -> str:
        """The env's robot: part of the results-store key (task, robot, policy, seed)."""
        return self.env.robot

    def policy_settings(self) -> dict[str, Any]:
        """The policy's settings as plain values (nested mappings as dicts again)."""
        return thaw_settings(self.policy_config)

    def translator_settings(self) -> dict[str, Any]:
        return thaw_settings(self.translator_config)


@dataclass(frozen=True)
class EpisodeRequest:
    """What an episode function is asked to do: run ``spec``, recording a video into the
    folder ``video_dir`` and keeping the first camera frame at ``frame_path`` where given.

    Where an episode's outputs go is part of the request, not of the spec: it changes no
    result, so it must not change the spec's hash or the store's key."""

    spec: EpisodeSpec
    video_dir: Path | None = None
    frame_path: Path | None = None


@dataclass(frozen=True)
class DecisionRecord:
    """One policy decision as the runner saw it."""

    action: str | None
    reason: str
    plan_ms: float
    uncertainty: float | None
    outcome: str | None  # "ok" or the skill's failure reason
    info: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Verdict:
    """The env's verdict on an episode, from the simulator, for scoring only.

    ``goal_atoms`` of the ``goal_total`` goal atoms hold at the end, the goal's objects
    are ``static`` and the hand is empty (``hand_empty``) after the tower had time to
    settle; ``success_at_end`` is the env's success then (all three). ``success_once``:
    the env's success held at some decision of the episode, read after every executed
    action (or at the end), so a report can tell a tower that stood and was knocked over
    later from one that never stood. ``success_once`` is ``None`` in rows of runs from
    before it was measured (see :mod:`nesy_maniskill.eval.store`)."""

    goal_atoms: int
    goal_total: int
    static: bool
    hand_empty: bool
    success_once: bool | None
    success_at_end: bool

    @property
    def goal_holds(self) -> bool:
        return self.goal_atoms == self.goal_total

    def first_failed(self) -> str | None:
        """The first condition of success that failed at the end, or ``None``."""
        if not self.goal_holds:
            return "goal false"
        if not self.static:
            return "not static"
        return None if self.hand_empty else "holding"


@dataclass(frozen=True)
class EpisodeResult:
    spec: EpisodeSpec
    success: bool
    actions: int  # all executed actions, information actions included
    info_actions: int
    plan_ms: tuple[float, ...]  # per decision
    perception_ms: tuple[float, ...]  # per perception call
    wall_s: float
    failure: str | None = None  # why it did not succeed ("budget", "policy_stopped", "error: ...")
    decisions: tuple[DecisionRecord, ...] = ()
    verdict: Verdict | None = None  # None: the episode function did not score it
