"""Per-robot facts the skills need: planning model, TCP link, gripper, speed limits, hand size.

The facts themselves live in the agent classes of :mod:`nesy_maniskill.tasks.robots`
(URDF and SRDF, TCP link, arm joints, the planning speed limits); :class:`RobotConfig`
gathers them with the hand's geometry so that the skills are written once. A robot is
added by an agent class with those attributes and one entry in ``_AGENTS``; its URDF/SRDF
must load in mplib and its TCP frame must follow ManiSkill's Panda convention (z along
the approach, y along the finger opening), which the UR5 does by design.
"""

from __future__ import annotations

from dataclasses import dataclass

from mani_skill.agents.base_agent import BaseAgent

from nesy_maniskill.planning.tolerance import Gripper
from nesy_maniskill.tasks.robots import UR5, Panda, PandaWristCam


@dataclass(frozen=True)
class HandGeometry:
    """The parallel-jaw hand, measured from its collision shapes in the TCP frame (m).

    Both robots carry the Franka hand, so one measurement serves both; a robot with another
    hand gets its own.
    """

    max_opening: float = 0.08  # distance between the open finger pads
    tip_below_tcp: float = 0.010  # how far the finger tips reach past the TCP along the approach
    palm_above_tcp: float = 0.037  # distance from the TCP back to the hand body (palm)
    finger_half_thickness: float = 0.011  # finger half-extent along TCP x (the pushing face)

    @property
    def gripper(self) -> Gripper:
        """The numbers that weigh a grasp (:mod:`nesy_maniskill.planning.tolerance`), as plain data."""
        return Gripper(self.max_opening, self.finger_half_thickness, self.tip_below_tcp)


@dataclass(frozen=True)
class RobotConfig:
    """What the motion planner and the skills must know about one robot."""

    uid: str
    urdf_path: str
    srdf_path: str
    move_group: str  # the TCP link mplib plans for
    arm_dof: int
    joint_vel_limit: float  # rad/s for every arm joint, used by mplib's time parameterisation
    joint_acc_limit: float  # rad/s^2
    reach: float = 1.2  # no TCP pose farther than this from the base origin is reachable (m)
    gripper_open: float = 1.0  # normalised gripper action (pd_joint_pos)
    gripper_closed: float = -1.0
    hand: HandGeometry = HandGeometry()

    def __post_init__(self) -> None:
        if self.arm_dof <= 0 or self.joint_vel_limit <= 0 or self.joint_acc_limit <= 0:
            raise ValueError(f"robot {self.uid!r}: arm_dof and joint limits must be positive")


def _config(agent: type[BaseAgent]) -> RobotConfig:
    """The planning facts of a NeSy agent class (:mod:`nesy_maniskill.tasks.robots`)."""
    return RobotConfig(
        uid=agent.uid,
        urdf_path=str(agent.urdf_path),
        srdf_path=str(agent.srdf_path),
        move_group=agent.ee_link_name,
        arm_dof=len(agent.arm_joint_names),
        joint_vel_limit=agent.planning_joint_vel_limit,
        joint_acc_limit=agent.planning_joint_acc_limit,
    )


_AGENTS: dict[str, type[BaseAgent]] = {cls.uid: cls for cls in (Panda, PandaWristCam, UR5)}
ROBOTS: tuple[str, ...] = tuple(_AGENTS)


def robot_config(uid: str) -> RobotConfig:
    """The skills' configuration for a robot uid, with a clear error for unknown robots."""
    if uid not in _AGENTS:
        raise ValueError(f"no skill configuration for robot {uid!r}; valid choices: {list(ROBOTS)}")
    return _config(_AGENTS[uid])
