"""Per-robot facts the skills need: planning model, TCP link, gripper, speed limits, hand size.

Everything robot-specific lives here so that the skills themselves are written once.
A robot is added by one :class:`RobotConfig` entry; its URDF/SRDF must load in mplib and
its TCP frame must follow ManiSkill's Panda convention (z along the approach, y along the
finger opening), which the UR5 of :mod:`nesy_maniskill.tasks.robots` does by design.
"""

from __future__ import annotations

from dataclasses import dataclass

from mani_skill.agents.robots.panda.panda import Panda
from mani_skill.agents.robots.panda.panda_wristcam import PandaWristCam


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


def _ur5_config() -> RobotConfig:
    # Imported lazily: the UR5 agent module registers itself with ManiSkill on import.
    from nesy_maniskill.tasks.robots.ur5 import SRDF_PATH, UR5, URDF_PATH

    return RobotConfig(
        uid="ur5",
        urdf_path=str(URDF_PATH),
        srdf_path=str(SRDF_PATH),
        move_group=UR5.ee_link_name,
        arm_dof=len(UR5.arm_joint_names),
        # The UR5's own limit is 3.15 rad/s; its stiff PD tracks 1.5 rad/s closely.
        joint_vel_limit=1.5,
        joint_acc_limit=2.0,
    )


def _panda_config(cls: type[Panda]) -> RobotConfig:
    urdf = str(cls.urdf_path)
    return RobotConfig(
        uid=cls.uid,
        urdf_path=urdf,
        srdf_path=urdf.replace(".urdf", ".srdf"),
        move_group=cls.ee_link_name,
        arm_dof=len(cls.arm_joint_names),
        # ManiSkill's own solutions use 0.9; Panda's soft PD (stiffness 1e3) lags beyond ~1.2.
        joint_vel_limit=1.2,
        joint_acc_limit=1.5,
    )


_BUILDERS = {
    "panda": lambda: _panda_config(Panda),
    "panda_wristcam": lambda: _panda_config(PandaWristCam),
    "ur5": _ur5_config,
}
ROBOTS: tuple[str, ...] = tuple(_BUILDERS)


def robot_config(uid: str) -> RobotConfig:
    """The skills' configuration for a robot uid, with a clear error for unknown robots."""
    try:
        return _BUILDERS[uid]()
    except KeyError:
        raise ValueError(f"no skill configuration for robot {uid!r}; valid choices: {list(ROBOTS)}") from None
