"""UR5 arm with a Franka (Panda) parallel-jaw hand, registered with ManiSkill as ``"ur5"``.

ManiSkill 3.0.1 ships no UR5 with a gripper and nothing can be downloaded, so the URDF in
``nesy_maniskill/assets/robots/ur5`` was written from the public UR5 kinematics (see the
comment at its top and ``NOTICE.md`` there). The hand, its TCP and the wrist camera are
placed exactly as on ManiSkill's Panda, so that code written against ``Panda`` (controllers'
action layout, ``tcp_pose`` with z along the approach and y along the finger opening,
``is_grasping``, ``build_grasp_pose``, ``hand_camera``) works unchanged with this robot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import sapien
import torch
from mani_skill.agents.base_agent import BaseAgent, Keyframe
from mani_skill.agents.controllers import (
    PDEEPosControllerConfig,
    PDEEPoseControllerConfig,
    PDJointPosControllerConfig,
    PDJointPosMimicControllerConfig,
    deepcopy_dict,
)
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import common
from mani_skill.utils.structs.actor import Actor
from mani_skill.utils.structs.pose import Pose

from nesy_maniskill.tasks.robots.stand import OBSERVE_KEYFRAME, ROBOT_BASE_POSE

ASSET_DIR = Path(__file__).resolve().parents[2] / "assets" / "robots" / "ur5"
"""Folder with the URDF, the SRDF and the hand meshes (package data of nesy_maniskill)."""
URDF_PATH = ASSET_DIR / "ur5_panda_gripper.urdf"
SRDF_PATH = ASSET_DIR / "ur5_panda_gripper.srdf"


REST_QPOS = np.array([-0.1784, -1.2886, 1.2928, -1.575, -1.5708, -1.7492, 0.04, 0.04])
"""Arm above the middle of the table with the gripper open and pointing down.

With the base at ``ROBOT_BASE_POSE`` this puts the TCP at world (0, 0, 0.30) with quaternion
(w, x, y, z) = (0, 1, 0, 0), which is Panda's rest orientation (fingers open along world y).
Higher than Panda's 0.17 m so that the wrist camera (90 degree field of view) sees the whole
object area, x and y within about +-0.3 m. Found by IK on the URDF and rounded to 1e-4 rad
(TCP within 0.1 mm).
"""

OBSERVE_QPOS = np.array([0.0, -2.0, 2.3, -1.87, -1.5708, 0.0, 0.04, 0.04])
"""The ``observe`` keyframe: arm tucked back towards the base, gripper down and open, so
the scene camera sees the whole workspace (the stacking episodes start here)."""


@register_agent()
class UR5(BaseAgent):
    """UR5 (6 revolute joints) + Franka hand (two mimicking prismatic fingers, 0..0.04 m each)."""

    uid = "ur5"
    urdf_path = str(URDF_PATH)
    srdf_path = str(SRDF_PATH)
    """Self-collision pairs; SAPIEN finds it beside the URDF, mplib needs it passed."""

    urdf_config = dict(
        _materials=dict(gripper=dict(static_friction=2.0, dynamic_friction=2.0, restitution=0.0)),
        link=dict(
            left_finger=dict(material="gripper", patch_radius=0.1, min_patch_radius=0.1),
            right_finger=dict(material="gripper", patch_radius=0.1, min_patch_radius=0.1),
        ),
    )

    keyframes = {
        "rest": Keyframe(qpos=REST_QPOS, pose=ROBOT_BASE_POSE),
        OBSERVE_KEYFRAME: Keyframe(qpos=OBSERVE_QPOS, pose=ROBOT_BASE_POSE),
    }

    arm_joint_names = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ]
    gripper_joint_names = ["left_finger_joint", "right_finger_joint"]
    ee_link_name = "ur5_tcp"
    flange_link_name = "tool0"
    """The UR flange (DH frame 6): z out of the flange."""
    camera_link_name = "camera_link"

    arm_joint_vel_limits = np.full(6, 3.15)
    """rad/s, as in the URDF (the real UR5's limit); mplib's time parameterisation needs them."""
    arm_joint_acc_limits = np.full(6, 3.15)
    """rad/s^2; the URDF has no acceleration limits, this is a conservative choice."""
    planning_joint_vel_limit = 1.5
    """rad/s for the skills' plans: the UR5's own limit is 3.15 rad/s; its stiff PD tracks
    1.5 rad/s closely."""
    planning_joint_acc_limit = 2.0
    """rad/s^2 for the skills' plans."""

    arm_stiffness = 1e4
    arm_damping = 3e2
    """Stiffer than Panda's 1e3/1e2: a joint-position step is reached within about three
    control steps (20 Hz) without overshoot, and a ``pd_ee_delta_pose`` command moves the TCP
    by about 80 % of the commanded delta in one step (Panda's gains give about 40 %)."""
    arm_force_limit = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
    """N m, the UR5's joint torque limits (size 3 shoulder/elbow drives, size 1 wrists)."""

    gripper_stiffness = 1e3
    gripper_damping = 1e2
    gripper_force_limit = 100

    @property
    def _controller_configs(self):
        arm_kwargs = dict(
            stiffness=self.arm_stiffness,
            damping=self.arm_damping,
            force_limit=self.arm_force_limit,
        )
        ee_kwargs = dict(arm_kwargs, ee_link=self.ee_link_name, urdf_path=self.urdf_path)
        arm_pd_joint_pos = PDJointPosControllerConfig(
            self.arm_joint_names, lower=None, upper=None, normalize_action=False, **arm_kwargs
        )
        arm_pd_joint_delta_pos = PDJointPosControllerConfig(
            self.arm_joint_names, lower=-0.1, upper=0.1, use_delta=True, **arm_kwargs
        )
        arm_pd_ee_delta_pos = PDEEPosControllerConfig(
            joint_names=self.arm_joint_names, pos_lower=-0.1, pos_upper=0.1, **ee_kwargs
        )
        arm_pd_ee_delta_pose = PDEEPoseControllerConfig(
            joint_names=self.arm_joint_names,
            pos_lower=-0.1,
            pos_upper=0.1,
            rot_lower=-0.1,
            rot_upper=0.1,
            **ee_kwargs,
        )
        arm_pd_ee_pose = PDEEPoseControllerConfig(
            joint_names=self.arm_joint_names,
            pos_lower=-2.0,
            pos_upper=2.0,
            use_delta=False,
            normalize_action=False,
            **ee_kwargs,
        )
        # Normalised action: -1 closes to -0.01 m (so thin objects are still squeezed), +1 opens
        # to 0.04 m per finger (8 cm between the pads), as on Panda.
        gripper = PDJointPosMimicControllerConfig(
            self.gripper_joint_names,
            lower=-0.01,
            upper=0.04,
            stiffness=self.gripper_stiffness,
            damping=self.gripper_damping,
            force_limit=self.gripper_force_limit,
            mimic={"right_finger_joint": {"joint": "left_finger_joint"}},
        )
        return deepcopy_dict(
            dict(
                pd_joint_delta_pos=dict(arm=arm_pd_joint_delta_pos, gripper=gripper),
                pd_joint_pos=dict(arm=arm_pd_joint_pos, gripper=gripper),
                pd_ee_delta_pos=dict(arm=arm_pd_ee_delta_pos, gripper=gripper),
                pd_ee_delta_pose=dict(arm=arm_pd_ee_delta_pose, gripper=gripper),
                pd_ee_pose=dict(arm=arm_pd_ee_pose, gripper=gripper),
            )
        )

    @property
    def _sensor_configs(self):
        return [
            CameraConfig(
                uid="hand_camera",
                pose=sapien.Pose(),
                width=128,
                height=128,
                fov=np.pi / 2,
                near=0.01,
                far=100,
                mount=self.robot.links_map[self.camera_link_name],
            )
        ]

    def _after_init(self):
        links = self.robot.links_map
        self.finger1_link = links["left_finger"]
        self.finger2_link = links["right_finger"]
        self.finger1pad_link = links["left_finger_pad"]
        self.finger2pad_link = links["right_finger_pad"]
        self.tcp = links[self.ee_link_name]
        self.flange = links[self.flange_link_name]

    def is_grasping(
        self, object: Actor, min_force: float = 0.5, max_angle: float = 85
    ) -> torch.Tensor:
        """Whether both fingers push on ``object`` (per sub-scene, bool tensor).

        Same test as Panda's: each finger's contact force with the object is at least
        ``min_force`` newtons and within ``max_angle`` degrees of that finger's opening
        direction, i.e. the object is squeezed between the pads rather than merely touched.
        """
        l_contact_forces = self.scene.get_pairwise_contact_forces(self.finger1_link, object)
        r_contact_forces = self.scene.get_pairwise_contact_forces(self.finger2_link, object)
        lforce = torch.linalg.norm(l_contact_forces, axis=1)
        rforce = torch.linalg.norm(r_contact_forces, axis=1)
        # direction in which each finger opens
        ldirection = self.finger1_link.pose.to_transformation_matrix()[..., :3, 1]
        rdirection = -self.finger2_link.pose.to_transformation_matrix()[..., :3, 1]
        langle = common.compute_angle_between(ldirection, l_contact_forces)
        rangle = common.compute_angle_between(rdirection, r_contact_forces)
        lflag = torch.logical_and(lforce >= min_force, torch.rad2deg(langle) <= max_angle)
        rflag = torch.logical_and(rforce >= min_force, torch.rad2deg(rangle) <= max_angle)
        return torch.logical_and(lflag, rflag)

    def is_static(self, threshold: float = 0.2) -> torch.Tensor:
        """Whether every arm joint moves slower than ``threshold`` rad/s (fingers ignored)."""
        qvel = self.robot.get_qvel()[..., :-2]
        return torch.max(torch.abs(qvel), 1)[0] <= threshold

    @property
    def tcp_pos(self) -> torch.Tensor:
        return self.tcp.pose.p

    @property
    def tcp_pose(self) -> Pose:
        return self.tcp.pose

    @property
    def gripper_opening(self) -> torch.Tensor:
        """Distance between the two finger pads in metres (0.08 when fully open)."""
        return torch.linalg.norm(self.finger1pad_link.pose.p - self.finger2pad_link.pose.p, axis=-1)

    build_grasp_pose = staticmethod(Panda.build_grasp_pose)
    """TCP pose from approach and closing directions and a centre; the TCP convention is
    Panda's, so Panda's construction applies as it is."""
