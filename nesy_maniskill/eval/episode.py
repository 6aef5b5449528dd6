"""One evaluation episode: the closed loop of perception, policy and skills.

The runner owns the loop so that policies stay pure deciders: it perceives through
the perception wrapper, asks the policy for an action, executes it through the skills,
and repeats until the policy stops, the action budget runs out, or the env reports
success. Everything a report needs is returned as plain data in an
:class:`EpisodeResult`; failures are recorded with a reason, never raised.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that determines one episode (hashable, so it can key a results store)."""

    task: str
    robot: str
    policy: str
    seed: int
    translator: str = "geometric"
    object_set: str = "auto"
    num_objects: int | tuple[int, int] | None = None
    goal_template: str | None = None
    max_actions: int = 20
    policy_config: tuple[tuple[str, Any], ...] = ()
    translator_config: tuple[tuple[str, Any], ...] = ()
    env_task: str | None = None
    """The registered task the env is made from when ``task`` names a variant of it
    (:mod:`nesy_maniskill.tasks.suite`); ``None``: ``task`` itself."""

    @property
    def registered_task(self) -> str:
        return self.env_task or self.task

    def policy_settings(self) -> dict[str, Any]:
        """The policy's settings as plain values (nested mappings as dicts again)."""
        from nesy_maniskill.eval.protocol import thaw_settings

        return thaw_settings(self.policy_config)

    def translator_settings(self) -> dict[str, Any]:
        from nesy_maniskill.eval.protocol import thaw_settings

        return thaw_settings(self.translator_config)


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


_VERDICT = re.compile(r" \[goal atoms (\d+)/(\d+), static (True|False), holding (True|False)\]$")


def with_verdict(failure: str, goal_satisfied: int, goal_total: int, static: bool, holding: bool) -> str:
    """A failure reason with the env's verdict on the final state appended, so a report can
    tell a knocked-over tower from one still rocking (:func:`failure_kind` reads it back)."""
    return f"{failure} [goal atoms {goal_satisfied}/{goal_total}, static {static}, holding {holding}]"


def failure_kind(failure: str | None) -> str:
    """The reason's kind (``budget``, ``policy_stopped``, ``error``, ...), with the verdict
    :func:`with_verdict` appended, if any, as its first failed condition: ``budget (not static)``."""
    text = failure or ""
    verdict = _VERDICT.search(text)
    kind = text[: verdict.start()] if verdict else text
    kind = kind.split(":")[0]
    if verdict is None:
        return kind
    satisfied, total, static, holding = verdict.groups()
    if satisfied != total:
        return f"{kind} (goal false)"
    if static == "False":
        return f"{kind} (not static)"
    return f"{kind} (holding)" if holding == "True" else kind
