"""The UR5 + Franka hand agent: loading, keyframe, controllers, kinematics, mplib, grasping."""

import os
import xml.etree.ElementTree as ET

os.environ.setdefault("MS_ASSET_DIR", "/work/shared/maniskill_assets")
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import gymnasium as gym  # noqa: E402
import mplib  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import pytorch_kinematics as pk  # noqa: E402
import sapien  # noqa: E402
import torch  # noqa: E402
from mani_skill.agents.registration import REGISTERED_AGENTS  # noqa: E402
from mani_skill.envs.sapien_env import BaseEnv  # noqa: E402
from mani_skill.utils.building import actors  # noqa: E402
from mani_skill.utils.registration import register_env  # noqa: E402
from mani_skill.utils.scene_builder.table import TableSceneBuilder  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from nesy_maniskill.tasks.robots import UR5  # noqa: E402
from nesy_maniskill.tasks.robots.ur5 import ROBOT_BASE_POSE  # noqa: E402

ENV_ID = "NesyUR5TableTest-v0"
CUBE_HALF = 0.025
CONTROL_MODES = [
    "pd_joint_delta_pos",
    "pd_joint_pos",
    "pd_ee_delta_pos",
    "pd_ee_delta_pose",
    "pd_ee_pose",
]


@register_env(ENV_ID, max_episode_steps=1000)
class UR5TableTestEnv(BaseEnv):
    """Table of TableSceneBuilder, the UR5 where Panda stands, one 5 cm cube at the origin."""

    SUPPORTED_ROBOTS = ["ur5"]
    SUPPORTED_REWARD_MODES = ["none"]

    def __init__(self, *args, **kwargs):
        super().__init__(*args, robot_uids="ur5", reward_mode="none", **kwargs)

    @property
    def _default_sensor_configs(self):
        return []

    def _load_agent(self, options: dict):
        super()._load_agent(options, ROBOT_BASE_POSE)

    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(self)
        self.table_scene.build()
        self.cube = actors.build_cube(
            self.scene,
            half_size=CUBE_HALF,
            color=[1, 0, 0, 1],
            name="cube",
            initial_pose=sapien.Pose([0, 0, CUBE_HALF]),
        )

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        # TableSceneBuilder.initialize only places the table for robots it does not know
        self.table_scene.initialize(env_idx)
        rest = self.agent.keyframes["rest"]
        self.agent.reset(rest.qpos)
        self.agent.robot.set_pose(rest.pose)
        self.cube.set_pose(sapien.Pose([0, 0, CUBE_HALF]))

    def evaluate(self):
        return {}

    def _get_obs_extra(self, info: dict):
        return {}


def make_env(control_mode: str, **kwargs):
    env = gym.make(ENV_ID, control_mode=control_mode, **kwargs)
    env.reset(seed=0)
    return env


def tcp_matrix(agent: UR5) -> np.ndarray:
    return agent.tcp_pose.to_transformation_matrix()[0].numpy()


def hold_action(env) -> np.ndarray:
    """An action that asks every controller to stay where it is, gripper open."""
    agent = env.unwrapped.agent
    mode = agent.control_mode
    if mode == "pd_joint_pos":
        arm = agent.robot.get_qpos()[0, :6].numpy()
    elif mode == "pd_ee_pose":
        pose = agent.controller.controllers["arm"].ee_pose_at_base
        quat_xyzw = pose.q[0].numpy()[[1, 2, 3, 0]]
        arm = np.concatenate([pose.p[0].numpy(), Rotation.from_quat(quat_xyzw).as_rotvec()])
    else:
        arm = np.zeros(agent.action_space.shape[0] - 1)
    return np.concatenate([arm, [1.0]]).astype(np.float32)


def ur5_dh_flange(q: np.ndarray) -> np.ndarray:
    """Flange pose in the DH base frame from Universal Robots' published UR5 DH table."""
    a = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
    d = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
    alpha = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]
    T = np.eye(4)
    for theta, ai, di, al in zip(q, a, d, alpha, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(al), np.sin(al)
        T = T @ np.array(
            [
                [ct, -st * ca, st * sa, ai * ct],
                [st, ct * ca, -ct * sa, ai * st],
                [0, sa, ca, di],
                [0, 0, 0, 1],
            ]
        )
    return T


def make_planner(agent: UR5) -> mplib.Planner:
    planner = mplib.Planner(
        urdf=UR5.urdf_path,
        srdf=UR5.srdf_path,
        user_link_names=[link.get_name() for link in agent.robot.get_links()],
        user_joint_names=[joint.get_name() for joint in agent.robot.get_active_joints()],
        move_group=UR5.ee_link_name,
        joint_vel_limits=UR5.arm_joint_vel_limits,
        joint_acc_limits=UR5.arm_joint_acc_limits,
    )
    planner.set_base_pose(agent.robot.pose.raw_pose[0].numpy())
    return planner


def test_agent_is_registered_and_loads():
    assert REGISTERED_AGENTS["ur5"].agent_cls is UR5
    env = make_env("pd_joint_pos")
    agent = env.unwrapped.agent
    assert isinstance(agent, UR5)
    assert [
        j.name for j in agent.robot.get_active_joints()
    ] == UR5.arm_joint_names + UR5.gripper_joint_names
    for name in ["ur5_tcp", "tool0", "hand", "left_finger", "right_finger", "camera_link"]:
        assert name in agent.robot.links_map
    srdf = ET.parse(UR5.srdf_path).getroot()
    for pair in srdf.findall("disable_collisions"):
        assert pair.get("link1") in agent.robot.links_map
        assert pair.get("link2") in agent.robot.links_map
    env.close()


def test_rest_keyframe_tcp_is_above_table_pointing_down_and_open():
    env = make_env("pd_joint_pos")
    agent = env.unwrapped.agent
    T = tcp_matrix(agent)
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.30], atol=1e-3)
    assert T[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.9999  # approach axis straight down
    assert abs(T[:3, 1] @ np.array([0.0, 1.0, 0.0])) > 0.9999  # fingers open along world y
    assert agent.gripper_opening[0].item() == pytest.approx(0.08, abs=1e-3)
    env.close()


@pytest.mark.parametrize("control_mode", CONTROL_MODES)
def test_controller_builds_and_holds_the_tcp(control_mode):
    env = make_env(control_mode)
    agent = env.unwrapped.agent
    expected_dim = {"pd_ee_delta_pos": 4}.get(control_mode, 7)
    assert agent.action_space.shape == (expected_dim,)
    start = tcp_matrix(agent)[:3, 3]
    for _ in range(3):
        env.step(hold_action(env))
    assert np.linalg.norm(tcp_matrix(agent)[:3, 3] - start) < 3e-3
    env.close()


@pytest.mark.parametrize("control_mode", ["pd_ee_delta_pose", "pd_ee_delta_pos"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_ee_delta_moves_tcp_by_about_the_commanded_delta(control_mode, axis):
    env = make_env(control_mode)
    agent = env.unwrapped.agent
    start = tcp_matrix(agent)
    delta = 0.02  # metres; the controller maps action 1.0 to 0.1 m
    action = hold_action(env)
    action[axis] = delta / 0.1
    env.step(action)
    for _ in range(5):
        env.step(hold_action(env))
    end = tcp_matrix(agent)
    moved = end[:3, 3] - start[:3, 3]
    assert 0.7 * delta < moved[axis] < 1.1 * delta
    assert np.linalg.norm(np.delete(moved, axis)) < 2e-3
    angle = Rotation.from_matrix(start[:3, :3].T @ end[:3, :3]).magnitude()
    assert angle < 0.02
    env.close()


def test_ee_delta_pose_turns_tcp_about_the_commanded_axis():
    env = make_env("pd_ee_delta_pose")
    agent = env.unwrapped.agent
    start = tcp_matrix(agent)
    action = hold_action(env)
    # ManiSkill 3.0.1 scales the rotation action by rot_lower (-0.1, as configured for Panda),
    # so +0.5 asks for -0.05 rad about the world z axis (root-aligned rotation), as on Panda.
    action[5] = 0.5
    env.step(action)
    for _ in range(5):
        env.step(hold_action(env))
    end = tcp_matrix(agent)
    rotvec = Rotation.from_matrix(end[:3, :3] @ start[:3, :3].T).as_rotvec()
    assert -0.055 < rotvec[2] < -0.035
    assert np.linalg.norm(rotvec[:2]) < 0.005
    assert np.linalg.norm(end[:3, 3] - start[:3, 3]) < 3e-3
    env.close()


def test_gripper_opens_to_8cm_and_closes():
    env = make_env("pd_joint_delta_pos")
    agent = env.unwrapped.agent
    # at the rest pose nothing is between the fingers
    closed = np.zeros(7, dtype=np.float32)
    closed[-1] = -1.0
    for _ in range(10):
        env.step(closed)
    assert agent.gripper_opening[0].item() < 0.003
    opened = np.zeros(7, dtype=np.float32)
    opened[-1] = 1.0
    for _ in range(15):
        env.step(opened)
    assert agent.gripper_opening[0].item() == pytest.approx(0.08, abs=2e-3)
    env.close()


def test_forward_kinematics_matches_ur5_dh_table():
    env = make_env("pd_joint_pos")
    agent = env.unwrapped.agent
    base = agent.robot.pose.to_transformation_matrix()[0].numpy()
    dh_base = np.diag([-1.0, -1.0, 1.0, 1.0])  # the DH base frame is base_link turned by pi about z
    tcp_offset = np.eye(4)
    tcp_offset[2, 3] = 0.01 + 0.1034  # coupling + Franka hand TCP, along the flange z axis
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        agent.robot.set_qpos(torch.tensor(np.concatenate([q, [0.02, 0.02]]), dtype=torch.float32))
        expected_flange = base @ dh_base @ ur5_dh_flange(q)
        flange = agent.flange.pose.to_transformation_matrix()[0].numpy()
        np.testing.assert_allclose(flange[:3, 3], expected_flange[:3, 3], atol=1e-3)
        np.testing.assert_allclose(flange[:3, :3], expected_flange[:3, :3], atol=1e-3)
        np.testing.assert_allclose(tcp_matrix(agent), expected_flange @ tcp_offset, atol=1e-3)
    env.close()


def test_gpu_ik_chain_matches_the_simulator():
    """ManiSkill's EE controllers on the GPU build this pytorch_kinematics chain from the URDF."""
    env = make_env("pd_joint_pos")
    agent = env.unwrapped.agent
    chain = pk.build_serial_chain_from_urdf(
        open(UR5.urdf_path, "rb").read(), end_link_name=UR5.ee_link_name
    )
    assert chain.get_joint_parameter_names() == UR5.arm_joint_names
    base = agent.robot.pose.to_transformation_matrix()[0].numpy()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, 6)
        agent.robot.set_qpos(torch.tensor(np.concatenate([q, [0.0, 0.0]]), dtype=torch.float32))
        fk = chain.forward_kinematics(torch.tensor(q, dtype=torch.float32)).get_matrix()[0]
        np.testing.assert_allclose(base @ fk.numpy(), tcp_matrix(agent), atol=1e-4)
    env.close()


def test_mplib_loads_urdf_and_srdf_and_plans_to_a_reachable_pose():
    env = make_env("pd_joint_pos")
    agent = env.unwrapped.agent
    planner = make_planner(agent)
    qpos = agent.robot.get_qpos()[0].numpy()
    assert planner.check_for_self_collision(planner.robot, qpos) == []
    goal = np.array([0.1, 0.15, 0.1, 0.0, 1.0, 0.0, 0.0])  # world frame, pointing down
    dt = env.unwrapped.control_timestep
    screw = planner.plan_screw(goal, qpos, time_step=dt)
    rrt = planner.plan_qpos_to_pose(goal, qpos, time_step=dt, planning_time=1)
    assert screw["status"] == "Success"
    assert rrt["status"] == "Success"
    path = rrt["position"]
    for q in np.concatenate([path, np.repeat(path[-1:], 5, axis=0)]):
        env.step(np.concatenate([q, [1.0]]).astype(np.float32))
    T = tcp_matrix(agent)
    np.testing.assert_allclose(T[:3, 3], goal[:3], atol=5e-3)
    assert T[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999
    env.close()


def test_box_is_grasped_and_lifted():
    env = make_env("pd_ee_delta_pose")
    agent, cube = env.unwrapped.agent, env.unwrapped.cube

    def move_to(target, gripper, steps):
        for _ in range(steps):
            err = np.asarray(target) - agent.tcp_pos[0].numpy()
            action = np.zeros(7, dtype=np.float32)
            action[:3] = np.clip(err / 0.1, -0.5, 0.5)
            action[-1] = gripper
            env.step(action)

    move_to([0.0, 0.0, CUBE_HALF], 1.0, 50)
    assert not agent.is_grasping(cube)[0]
    np.testing.assert_allclose(agent.tcp_pos[0].numpy(), [0.0, 0.0, CUBE_HALF], atol=3e-3)
    move_to([0.0, 0.0, CUBE_HALF], -1.0, 15)
    assert agent.is_grasping(cube)[0]
    move_to([0.0, 0.0, 0.2], -1.0, 30)
    assert cube.pose.p[0, 2].item() > 0.18
    assert agent.is_grasping(cube)[0]
    assert agent.is_static(0.2)[0]
    env.close()


@pytest.mark.slow
def test_wrist_camera_looks_along_the_approach_direction():
    env = make_env("pd_joint_pos", obs_mode="rgb")
    obs, _ = env.reset(seed=0)
    rgb = obs["sensor_data"]["hand_camera"]["rgb"][0].numpy()
    assert rgb.shape == (128, 128, 3)
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 60) & (rgb[..., 2] < 60)
    rows, cols = np.nonzero(red)
    assert red.sum() > 20  # the cube right below the TCP is in view ...
    assert abs(rows.mean() - 64) < 16 and abs(cols.mean() - 64) < 16  # ... near the centre
    env.close()
