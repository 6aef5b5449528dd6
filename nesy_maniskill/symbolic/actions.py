"""Symbolic actions: what a policy decides and a skill executes.

A policy never touches the simulator. It returns a :class:`SymbolicAction`; the
runner hands it to the skill library, which returns an :class:`ActionOutcome`.
Keeping both as plain frozen data lets every policy be tested without physics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from nesy_maniskill.symbolic.atoms import ObjectEstimate

TABLE = "table"
"""The name of the table surface in actions and PDDL problems (never an object name)."""


class ActionKind(StrEnum):
    PICK = "pick"  # pick(obj)
    PLACE = "place"  # place(obj, target) with target an object name or TABLE
    LOOK_CLOSER = "look_closer"  # look_closer(obj): information only
    PUSH_OBSTACLE = "push_obstacle"  # push_obstacle(obstacle, occluded): information only

    @property
    def informative(self) -> bool:
        """Information actions change what is known, not (intentionally) the world."""
        return self in (ActionKind.LOOK_CLOSER, ActionKind.PUSH_OBSTACLE)

    @property
    def arity(self) -> int:
        return {"pick": 1, "place": 2, "look_closer": 1, "push_obstacle": 2}[self.value]


@dataclass(frozen=True)
class SymbolicAction:
    """A grounded operator, e.g. ``place(o0, o1)`` or ``place(o0, table)``."""

    kind: ActionKind
    args: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.args) != self.kind.arity:
            raise ValueError(f"{self.kind.value} takes {self.kind.arity} argument(s), got {self.args}")

    def __str__(self) -> str:
        return f"{self.kind.value}({', '.join(self.args)})"

    __repr__ = __str__

    def pddl_str(self) -> str:
        return f"({self.kind.value} {' '.join(self.args)})"

    @property
    def located_args(self) -> tuple[str, ...]:
        """The objects whose estimated poses the skills move the arm to: every argument
        but the table and, for a place, the held object (it moves from the hand). An
        action on an object without an estimate cannot run."""
        args = self.args[1:] if self.kind is ActionKind.PLACE else self.args
        return tuple(a for a in args if a != TABLE)


@dataclass(frozen=True)
class ActionOutcome:
    """What executing one action through the skills did (reported, never raised)."""

    action: SymbolicAction
    success: bool
    steps: int = 0
    seconds: float = 0.0
    failure: str | None = None  # e.g. "unreachable", "grasp_slipped", "collision", "planning_timeout"
    info: dict = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class Moved:
    """An object a skill moved, and where the skill left it as the skill knows it.

    ``resting`` is the commanded resting pose (what the skill aimed for, known without
    reading the simulator) with the covariance of the skill's execution error; ``None``
    where the skill can state no resting pose: it lifted the object into the hand, or a
    motion that had started failed on the way. Perception carries it between views
    (:mod:`nesy_maniskill.perception.tracking`); this plain value is what lets the skills
    report it without perception importing the skills.
    """

    name: str
    resting: ObjectEstimate | None = None

    def __post_init__(self) -> None:
        if self.resting is not None and self.resting.name != self.name:
            raise ValueError(f"the resting pose of {self.name!r} names {self.resting.name!r}")
