"""The world an episode runs in, as one value: :class:`EnvConfig`, and :func:`make_env`.

What defines the world (which registered task, robot, objects, goal, sensor model, domain
randomization and camera size) is declared here once; protocols, episode specs, the
evaluator's runner, datasets, demos and benches all hold an ``EnvConfig`` and build their
env through :func:`make_env`. How the env is *used* (``obs_mode``, ``render_mode``,
``control_mode``, ...) is the caller's business and stays a keyword argument of ``make_env``.

This module imports no ManiSkill (``make_env`` does, when it is called), so a protocol can
hold and check configs cheaply.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from nesy_maniskill.errors import UserError
from nesy_maniskill.registration import TASKS, env_id
from nesy_maniskill.tasks.objects import OBJECT_SETS
from nesy_maniskill.tasks.scenes import GoalTemplate, check_num_objects
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR, available_sensors

ROBOTS = ("panda", "panda_wristcam", "ur5")
"""The robots every stacking task supports (``NeSyStackEnv.SUPPORTED_ROBOTS``)."""
DEFAULT_CAMERA_SIZE = 224
"""The scene and wrist cameras' size in pixels unless a config says otherwise."""


class EnvConfigError(UserError, ValueError):
    """An env config that names no valid world; the message names the valid choices."""


@dataclass(frozen=True)
class EnvConfig:
    """What defines the world of an episode (``None``: the registered task's default).

    ``num_objects`` is an int or a ``(low, high)`` range within 3-10 (a list is taken as
    the range, as YAML and JSON write it); ``wrist_camera_size`` ``None``: ``camera_size``.
    """

    task: str
    robot: str = "panda"
    object_set: str = "auto"
    num_objects: int | tuple[int, int] | None = None
    goal_template: str | None = None
    sensor: str = DEFAULT_SENSOR
    domain_randomization: bool = False
    camera_size: int = DEFAULT_CAMERA_SIZE
    wrist_camera_size: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.num_objects, list):  # hashable, whoever built it
            object.__setattr__(self, "num_objects", tuple(self.num_objects))

    def check(self) -> EnvConfig:
        """``self`` if it names a valid world, else an :class:`EnvConfigError` of one line."""
        for key, value, valid in (
            ("task", self.task, list(TASKS)), ("robot", self.robot, list(ROBOTS)),
            ("object_set", self.object_set, list(OBJECT_SETS)), ("sensor", self.sensor, available_sensors()),
        ):
            if value not in valid:
                raise EnvConfigError(f"unknown {key} {value!r}; valid choices: {valid}")
        if not isinstance(self.domain_randomization, bool):
            raise EnvConfigError(f"domain_randomization must be True or False, got {self.domain_randomization!r}")
        for key in ("camera_size", "wrist_camera_size"):
            value = getattr(self, key)
            if (value is not None or key == "camera_size") and (
                isinstance(value, bool) or not isinstance(value, int) or value < 1
            ):
                raise EnvConfigError(f"{key} must be a positive number of pixels, got {value!r}")
        try:
            most = None if self.num_objects is None else check_num_objects(self.num_objects)[1]
            if self.goal_template is not None:
                needs = len(GoalTemplate.parse(self.goal_template).variables)
                if most is not None and needs > most:
                    raise ValueError(f"goal {self.goal_template!r} needs {needs} objects, num_objects allows {most}")
        except ValueError as e:
            raise EnvConfigError(str(e)) from None
        return self

    def env_kwargs(self) -> dict[str, Any]:
        """The keyword arguments the registered env takes for this world."""
        return dict(
            robot_uids=self.robot, object_set=self.object_set, num_objects=self.num_objects,
            goal_template=self.goal_template, sensor=self.sensor, domain_randomization=self.domain_randomization,
            camera_size=self.camera_size, wrist_camera_size=self.wrist_camera_size,
        )


def make_env(config: EnvConfig, **gym_kwargs: Any) -> Any:
    """The gymnasium env of ``config``'s world; ``gym_kwargs`` (``obs_mode``,
    ``render_mode``, ``control_mode``, ...) say how it is used."""
    import gymnasium as gym

    import nesy_maniskill  # noqa: F401  (registers the envs and robots)

    clash = sorted(set(gym_kwargs) & set(config.env_kwargs()))
    if clash:
        raise TypeError(f"make_env: {clash} belong to the EnvConfig, not to the keyword arguments")
    return gym.make(env_id(config.check().task), **config.env_kwargs(), **gym_kwargs)
