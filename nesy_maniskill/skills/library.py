"""The motion-planned skills behind one name, and the dispatcher from a symbolic action.

:class:`SkillLibrary` builds the :class:`~nesy_maniskill.skills.driver.Driver` and the
:class:`~nesy_maniskill.skills.arm.Arm` for one env and robot, offers the four skills
(:mod:`~nesy_maniskill.skills.pick`, :mod:`~nesy_maniskill.skills.place`,
:mod:`~nesy_maniskill.skills.push`, :mod:`~nesy_maniskill.skills.look`) and maps a
:class:`SymbolicAction` to one of them (:meth:`SkillLibrary.execute`). Skills act on
estimates, never raise for physical failures (they report them in the outcome), and
raise only for misuse (unknown names, contradictory arguments). Every skill hands back a
:class:`~nesy_maniskill.skills.result.SkillResult`: the outcome for the policy, and for
perception the view it rendered or where it put the object it moved.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from nesy_maniskill.skills.arm import Arm, Held
from nesy_maniskill.skills.config import SkillConfig
from nesy_maniskill.skills.driver import CONTROL_MODE, Driver
from nesy_maniskill.skills.look import look_closer
from nesy_maniskill.skills.pick import pick
from nesy_maniskill.skills.place import place, place_on_table
from nesy_maniskill.skills.push import push, push_obstacle
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.skills.robots import RobotConfig
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate


class SkillLibrary:
    """The skills for one env and one robot (see :class:`~nesy_maniskill.skills.driver.Driver`
    for what ``env``, ``robot`` and ``config`` may be); ``driver`` steps the simulator.
    ``seed`` is the episode's: the motion planner's random choices derive from it, so an
    episode plans the same motions however often, and wherever, it is run."""

    CONTROL_MODE = CONTROL_MODE

    def __init__(
        self, env, robot: str | RobotConfig | None = None, config: SkillConfig | None = None, seed: int = 0,
    ) -> None:
        self.driver = Driver(env, robot, config)
        self.arm = Arm(self.driver, seed)

    @property
    def held(self) -> Held | None:
        """What the hand believes it holds."""
        return self.arm.held

    def settle_and_evaluate(self) -> dict:
        """The env's score once the scene has come to rest (see :meth:`Driver.settle_and_evaluate`)."""
        return self.driver.settle_and_evaluate()

    def pick(self, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None = None) -> SkillResult:
        """See :func:`nesy_maniskill.skills.pick.pick`."""
        return pick(self.arm, obj, estimate, obstacles)

    def place(
        self, obj: str, on: ObjectEstimate | None = None, at: Sequence[float] | None = None,
        obstacles: Mapping[str, ObjectEstimate] | None = None,
    ) -> SkillResult:
        """See :func:`nesy_maniskill.skills.place.place`."""
        return place(self.arm, obj, on, at, obstacles)

    def push(
        self, obj: str, estimate: ObjectEstimate, direction: Sequence[float], distance: float,
        obstacles: Mapping[str, ObjectEstimate] | None = None, hidden: str = TABLE,
    ) -> SkillResult:
        """See :func:`nesy_maniskill.skills.push.push`."""
        return push(self.arm, obj, estimate, direction, distance, obstacles, hidden)

    def look_closer(self, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None = None) -> SkillResult:
        """See :func:`nesy_maniskill.skills.look.look_closer`."""
        return look_closer(self.arm, obj, estimate, obstacles)

    def execute(self, action: SymbolicAction, estimates: Mapping[str, ObjectEstimate]) -> SkillResult:
        """Run a symbolic action with the skills, on the given estimates of every object.

        ``pick(x)``, ``place(x, y)`` (on y's estimate), ``place(x, table)`` (a free table
        spot, :func:`~nesy_maniskill.skills.place.place_on_table`), ``look_closer(x)``
        (the result carries the wrist view) and ``push_obstacle(o, x)`` (o pushed
        sideways off the scene camera's line of sight to x). Pick, place and push report
        the object they moved (``SkillResult.moved``).
        """
        unknown = [a for a in action.located_args if a not in estimates]
        if unknown:
            raise ValueError(f"{action}: no estimate for {unknown}; estimated objects: {sorted(estimates)}")
        kind, args = action.kind, action.args
        if kind is ActionKind.LOOK_CLOSER:
            return look_closer(self.arm, args[0], estimates[args[0]], estimates)
        if kind is ActionKind.PICK:
            return pick(self.arm, args[0], estimates[args[0]], estimates)
        if kind is ActionKind.PUSH_OBSTACLE:
            return push_obstacle(self.arm, args[0], args[1], estimates)
        if args[1] == TABLE:
            return place_on_table(self.arm, args[0], estimates)
        return place(self.arm, args[0], on=estimates[args[1]], obstacles=estimates)
