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
:meth:`SkillLibrary.success_probability` weighs a pick or a place before it is tried
(:mod:`nesy_maniskill.planning.tolerance`, with this robot's hand).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from nesy_maniskill.planning.tolerance import in_hand_variance, place_probability
from nesy_maniskill.skills.arm import Arm, Held
from nesy_maniskill.skills.config import SkillConfig
from nesy_maniskill.skills.driver import CONTROL_MODE, Driver
from nesy_maniskill.skills.geometry import Box, closing_angle, place_yaws
from nesy_maniskill.skills.look import look_closer
from nesy_maniskill.skills.pick import Refiner, grasp_angle, grasp_probability, pick
from nesy_maniskill.skills.place import place, place_on_table
from nesy_maniskill.skills.push import push, push_obstacle
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.skills.robots import RobotConfig
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle


class SkillLibrary:
    """The skills for one env and one robot (see :class:`~nesy_maniskill.skills.driver.Driver`
    for what ``env``, ``robot`` and ``config`` may be); ``driver`` steps the simulator.
    ``seed`` is the episode's: the motion planner's random choices derive from it, so an
    episode plans the same motions however often, and wherever, it is run.

    ``refiner`` lets a pick look with the wrist camera before it grasps
    (:data:`~nesy_maniskill.skills.pick.Refiner`); without one no pick looks."""

    CONTROL_MODE = CONTROL_MODE

    def __init__(
        self, env, robot: str | RobotConfig | None = None, config: SkillConfig | None = None, seed: int = 0,
        refiner: Refiner | None = None,
    ) -> None:
        self.driver = Driver(env, robot, config)
        self.arm = Arm(self.driver, seed)
        self.refiner = refiner

    @property
    def held(self) -> Held | None:
        """What the hand believes it holds."""
        return self.arm.held

    def settle_and_evaluate(self) -> dict:
        """The env's score once the scene has come to rest (see :meth:`Driver.settle_and_evaluate`)."""
        return self.driver.settle_and_evaluate()

    def pick(self, obj: str, estimate: ObjectEstimate, obstacles: Mapping[str, ObjectEstimate] | None = None) -> SkillResult:
        """See :func:`nesy_maniskill.skills.pick.pick`."""
        return pick(self.arm, obj, estimate, obstacles, self.refiner)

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
            return pick(self.arm, args[0], estimates[args[0]], estimates, self.refiner)
        if kind is ActionKind.PUSH_OBSTACLE:
            return push_obstacle(self.arm, args[0], args[1], estimates)
        if args[1] == TABLE:
            return place_on_table(self.arm, args[0], estimates)
        return place(self.arm, args[0], on=estimates[args[1]], obstacles=estimates)

    def success_probability(self, action: SymbolicAction, estimates: Mapping[str, ObjectEstimate]) -> float | None:
        """The odds that ``action`` works on these estimates, from their covariances.

        ``pick(x)``: that the fingers close on x without striking it (the first grasp the
        pick would try, on x's estimate as it stands). ``place(x, y)``: that x's centre
        comes down over y's top, from y's covariance, the placement's execution error and
        x's error in the hand (along the finger faces; the grasp's if x is held, else the
        one picking x's estimate would leave), at the first yaw the place would try.
        ``None`` where the odds are not modelled (looks, pushes, places on the table) or
        the estimates state no covariance.
        """
        unknown = [a for a in action.located_args if a not in estimates]
        if unknown:
            raise ValueError(f"{action}: no estimate for {unknown}; estimated objects: {sorted(estimates)}")
        kind, args = action.kind, action.args
        if kind is ActionKind.PICK:
            return grasp_probability(self.arm, estimates[args[0]])
        if kind is not ActionKind.PLACE or args[1] == TABLE:
            return None
        obj, support = estimates[args[0]], estimates[args[1]]
        held = self.arm.held if self.arm.check_held() and self.arm.held.name == args[0] else None
        if held is not None:
            size, yaw_offset, var = held.size, held.yaw_offset, held.in_hand_var
            held_yaw = wrap_angle(closing_angle(self.driver.tcp_pose()) + yaw_offset)
        else:
            angle = grasp_angle(self.arm, obj)
            if angle is None:  # it cannot be picked, let alone placed
                return 0.0
            size, held_yaw = obj.size, obj.yaw
            yaw_offset = wrap_angle(obj.yaw - angle)
            var = in_hand_variance(obj, angle)
        if var is None:
            return None
        release_yaw = place_yaws(size, held_yaw, Box.from_estimate(support))[0]
        return place_probability(var, release_yaw - yaw_offset, support, np.asarray(self.arm.config.place_std[:2]))
