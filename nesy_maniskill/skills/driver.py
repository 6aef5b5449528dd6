"""The one module that steps the simulator for the skills and knows its control mode.

:class:`Driver` writes PD joint targets, follows trajectories, waits, and reads what a
real arm senses: its joint positions, its TCP pose, and whether the fingers squeeze
something (ManiSkill's ``agent.is_grasping``, which reads finger contact forces: it
stands in for a gripper's width/force sensing).

Speed: ``env.step`` evaluates the task and builds observations after every control
step, which here costs about ten times the physics, and ManiSkill's controller spends
more time in Python than the physics takes. The driver therefore writes the PD joint
targets straight into PhysX (what the ``pd_joint_pos`` controllers would write: arm
targets as given, both fingers at the gripper action mapped onto [lower, upper], plus the
planned joint velocities as velocity targets, as ``pd_joint_pos_vel`` would) and steps the
scene itself, counting the steps in the env's ``elapsed_steps``; the two ManiSkill
internals that takes are in :mod:`nesy_maniskill.tasks.internals`. Set
``SkillConfig(step_through_env=True)`` when a wrapper (a recorder) must see every step.
"""

from __future__ import annotations

import numpy as np
import sapien
from mani_skill.agents.controllers import PDJointPosController, PDJointPosMimicController

from nesy_maniskill.skills.config import SkillConfig
from nesy_maniskill.skills.motion import Trajectory
from nesy_maniskill.skills.robots import RobotConfig, robot_config
from nesy_maniskill.tasks.internals import count_control_step, physx_joints

CONTROL_MODE = "pd_joint_pos"
"""The control mode the driver's targets mean (and the only one it accepts)."""


class Driver:
    """Steps one env's robot for the skills; ``env`` may be wrapped (see ``step_through_env``).

    ``env`` is a NeSy stacking env (or any ManiSkill env with ``objects``) in control mode
    :data:`CONTROL_MODE`; ``robot`` defaults to the env's robot uid.
    """

    def __init__(self, env, robot: str | RobotConfig | None = None, config: SkillConfig | None = None) -> None:
        self.outer_env = env
        self.env = env.unwrapped
        if self.env.control_mode != CONTROL_MODE:
            raise ValueError(f"skills need control_mode={CONTROL_MODE!r}, the env uses {self.env.control_mode!r}")
        if robot is None:
            robot = self.env.robot_uids
        self.robot = robot if isinstance(robot, RobotConfig) else robot_config(robot)
        if self.robot.uid != self.env.robot_uids:
            raise ValueError(f"skills configured for {self.robot.uid!r} but the env runs {self.env.robot_uids!r}")
        self.config = config or SkillConfig()
        self.agent = self.env.agent
        self._arm_joints, self._finger_joints, self._finger_range = self._drives()
        self._sim_steps = self.env.sim_freq // self.env.control_freq
        self.steps = 0  # control steps taken through this driver so far
        self._gripper = self.robot.gripper_open
        self._last_target: np.ndarray | None = None
        self._tcp_to_camera: dict[str, sapien.Pose] = {}
        self._intrinsics: dict[str, tuple[np.ndarray, int, int]] = {}

    def _drives(self) -> tuple[list, list, tuple[float, float]]:
        """The PhysX joints behind the arm and gripper controllers, checked to be plain PD."""
        ctrl = getattr(self.agent.controller, "controllers", {})
        arm, grip = ctrl.get("arm"), ctrl.get("gripper")
        ok = (
            arm is not None and grip is not None
            and type(arm) is PDJointPosController
            and not (arm.config.use_delta or arm.config.use_target or arm.config.interpolate or arm.config.normalize_action)
            and type(grip) in (PDJointPosController, PDJointPosMimicController)
            and grip.config.normalize_action and not grip.config.use_delta
            and len(arm.joints) == self.robot.arm_dof
        )
        if not ok:
            raise ValueError(
                f"robot {self.robot.uid!r}: the skills drive a plain absolute 'arm' PD controller and a "
                "normalised 'gripper' PD controller; this controller layout differs"
            )
        return physx_joints(arm.joints), physx_joints(grip.joints), (float(grip.config.lower), float(grip.config.upper))

    # ------------------------------------------------------------------ sensing
    def arm_qpos(self) -> np.ndarray:
        return self.agent.robot.get_qpos()[0, : self.robot.arm_dof].cpu().numpy().astype(np.float64)

    def finger_qpos(self) -> np.ndarray:
        """Finger joint positions (m): the gripper's width reading."""
        return self.agent.robot.get_qpos()[0, self.robot.arm_dof :].cpu().numpy().astype(np.float64)

    def tcp_pose(self) -> sapien.Pose:
        return self.agent.tcp.pose.sp

    def grasping(self, name: str) -> bool:
        """The tactile signal: both fingers press on the named object."""
        return bool(self.agent.is_grasping(self.env.objects[name])[0])

    def camera_pose(self, camera: str) -> sapien.Pose:
        """Where the camera is now, in the world frame."""
        cam = self.env.scene.sensors[camera].camera.global_pose
        return cam.sp if hasattr(cam, "sp") else cam

    def tcp_to_camera(self, camera: str) -> sapien.Pose:
        """A wrist camera's pose in the TCP frame (fixed by the mount: calibration, read once)."""
        if camera not in self._tcp_to_camera:
            self._tcp_to_camera[camera] = self.tcp_pose().inv() * self.camera_pose(camera)
        return self._tcp_to_camera[camera]

    def camera_intrinsics(self, camera: str) -> tuple[np.ndarray, int, int]:
        """A camera's pinhole intrinsics (3, 3, OpenCV) and its image width and height in
        pixels (calibration, read once): what a viewpoint needs to keep an object in view."""
        if camera not in self._intrinsics:
            sensor = self.env.scene.sensors[camera]
            k = sensor.get_params()["intrinsic_cv"]
            k = (k.cpu().numpy() if hasattr(k, "cpu") else np.asarray(k)).reshape(-1, 3, 3)[0]
            self._intrinsics[camera] = (k.astype(np.float64), int(sensor.config.width), int(sensor.config.height))
        return self._intrinsics[camera]

    # ------------------------------------------------------------------ stepping
    def step(self, arm_q: np.ndarray, arm_v: np.ndarray | None = None) -> None:
        """One control step towards ``arm_q``; ``arm_v`` (the planned joint velocity) becomes
        the drives' velocity target, so the PD damping follows the motion instead of
        braking it (without it Panda's gains lag ~0.1 rad behind at 1 rad/s)."""
        if self.config.step_through_env:
            self.outer_env.step(np.hstack([arm_q, self._gripper]).astype(np.float32))
        else:
            vel = np.zeros(len(arm_q)) if arm_v is None else arm_v
            for joint, target, v in zip(self._arm_joints, arm_q, vel, strict=True):
                joint.set_drive_target(float(target))
                joint.set_drive_velocity_target(float(v))
            lo, hi = self._finger_range
            finger = lo + (float(np.clip(self._gripper, -1.0, 1.0)) + 1.0) / 2.0 * (hi - lo)
            for joint in self._finger_joints:
                joint.set_drive_target(finger)
            for _ in range(self._sim_steps):
                self.env.scene.step()
            count_control_step(self.env)
        self._last_target = np.asarray(arm_q, dtype=np.float64)
        self.steps += 1

    def follow(self, traj: Trajectory) -> float:
        """Track a trajectory, hold its end, and return the remaining joint error (rad)."""
        pos = traj.positions
        padded = np.vstack([pos[:1], pos, pos[-1:]])
        vel = (padded[2:] - padded[:-2]) / (2 * self.env.control_timestep)
        vel[-1] = 0.0
        for q, v in zip(pos, vel, strict=True):
            self.step(q, v)
        for _ in range(self.config.settle_steps):
            self.step(traj.final)
        return float(np.max(np.abs(self.arm_qpos() - traj.final)))

    def wait(self, steps: int) -> None:
        """Hold the arm where it was last sent for ``steps`` control steps (let the scene settle)."""
        q = self._hold_q()
        for _ in range(steps):
            self.step(q)

    def set_gripper(self, value: float, steps: int) -> None:
        """Command the gripper and hold the arm for ``steps``; opening waits (up to twice as
        long) until the fingers are nearly fully open, as a gripper's width reading tells,
        so that a retreat never drags a released object along."""
        self._gripper = value
        q = self._hold_q()
        for _ in range(steps):
            self.step(q)
        if value == self.robot.gripper_open:
            wide = 0.95 * self._finger_range[1]
            for _ in range(steps):
                if np.all(self.finger_qpos() >= wide):
                    break
                self.step(q)

    def settle_and_evaluate(self, max_steps: int = 300, every: int = 10) -> dict:
        """The env's ``evaluate()``, giving a tower just built up to ``max_steps`` control
        steps (15 s) to come to rest, the arm holding still, before "static" counts against it.

        Why 15 s: a YCB soup can placed on the Rubik's cube was measured rocking at 2-8 cm/s
        for 12 s before it came to rest for good (``nesy_check``, clear_stack / panda / seed
        506), so the earlier 3 s scored a tower that stands as "not static". Only the
        simulator steps here (no rendering), and the loop ends as soon as the env scores
        success, so a longer window costs nothing for episodes that already succeed."""
        scored = self.env.evaluate()
        for _ in range(max_steps // every):
            if bool(scored["success"][0]):
                break
            self.wait(every)
            scored = self.env.evaluate()
        return scored

    def _hold_q(self) -> np.ndarray:
        return self.arm_qpos() if self._last_target is None else self._last_target
