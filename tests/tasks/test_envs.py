"""The registered envs: reset/step in every obs mode, determinism, ground truth, wrappers, errors."""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

import nesy_maniskill  # noqa: F401
from nesy_maniskill.symbolic import Clear, On, Touching
from nesy_maniskill.tasks import TASKS
from nesy_maniskill.tasks.assets import FALLBACK_WARNED
from nesy_maniskill.tasks.capture import SCENE_CAMERA, WRIST_CAMERA
from nesy_maniskill.tasks.robots import OBSERVE_KEYFRAME

OBS_MODES = ["none", "state", "state_dict", "sensor_data", "rgb", "depth", "segmentation", "rgb+depth+segmentation"]


@pytest.fixture(scope="module")
def simple_env():
    env = gym.make("NeSySimpleStack-v1", robot_uids="panda", num_objects=6, obs_mode="rgb+depth+segmentation", render_mode="rgb_array")
    yield env
    env.close()


@pytest.mark.parametrize("obs_mode", OBS_MODES)
def test_every_obs_mode_resets_and_steps(obs_mode):
    env = gym.make("NeSySimpleStack-v1", obs_mode=obs_mode, object_set="primitive", num_objects=4)
    obs, info = env.reset(seed=1)
    assert "success" in info and info["success"].shape == (1,)
    obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs2) or obs_mode in ("none", "state_dict") or isinstance(obs2, dict)
    if obs_mode == "rgb+depth+segmentation":
        cam = obs2["sensor_data"][SCENE_CAMERA]
        assert cam["rgb"].shape == (1, 224, 224, 3)
        assert cam["depth"].shape == (1, 224, 224, 1)
        assert cam["segmentation"].shape == (1, 224, 224, 1)
    env.close()


@pytest.mark.ycb
@pytest.mark.parametrize("task", list(TASKS))
def test_each_task_with_ycb_resets_steps_and_scores(task):
    env = gym.make(TASKS[task], obs_mode="rgb+depth+segmentation", object_set="ycb")
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    assert base.object_set == "ycb"
    assert len(base.goal) == {"simple_stack": 2, "deep_stack": 3, "clear_stack": 2}[task]
    assert not base.symbolic_state().holds(base.goal)
    assert not bool(info["success"][0])
    env.step(None)
    env.close()


def test_same_seed_same_scene_and_goal(simple_env):
    """Layout, goal and symbols repeat exactly; settled poses too (the tight, history-proof
    comparison of observations and state dicts is in ``test_seeded_reset.py``)."""
    base = simple_env.unwrapped
    simple_env.reset(seed=11)
    layout, state = base.layout, base.symbolic_state()
    poses = {n: base.objects[n].pose.raw_pose.clone() for n in base.object_names}
    simple_env.reset(seed=12)
    assert base.layout != layout
    simple_env.reset(seed=11)
    assert base.layout == layout
    assert base.goal == layout.goal
    assert base.symbolic_state() == state
    for n in base.object_names:
        torch.testing.assert_close(base.objects[n].pose.raw_pose, poses[n], atol=1e-2, rtol=0)


def test_true_stack_at_reset_matches_layout(simple_env):
    base = simple_env.unwrapped
    for seed in range(4):
        simple_env.reset(seed=seed)
        state = base.symbolic_state()
        for o in base.layout.objects:
            if o.support is not None:
                assert On(o.name, o.support) in state
                assert Touching(o.name, o.support) in state
                assert Clear(o.support) not in state


def place(base, name, xyz, yaw=0.0):
    from mani_skill.utils.structs.pose import Pose
    from transforms3d.euler import euler2quat

    q = torch.tensor(np.asarray([euler2quat(0, 0, yaw)]), dtype=torch.float32)
    base.objects[name].set_pose(Pose.create_from_pq(p=torch.tensor([xyz], dtype=torch.float32), q=q))
    base.objects[name].set_linear_velocity(torch.zeros(1, 3))
    base.objects[name].set_angular_velocity(torch.zeros(1, 3))


def test_ground_truth_on_hand_built_simulated_scene():
    """A stack of three, a pair side by side and touching, one far away."""
    env = gym.make("NeSySimpleStack-v1", obs_mode="none", object_set="primitive", num_objects=6)
    env.reset(seed=0)
    base = env.unwrapped
    names = base.object_names
    by_model = {base.object_specs[n].model_id: n for n in names}
    # Re-draw until the episode has the models we need (the pool holds all of them).
    for seed in range(1, 200):
        needed = {"003_cracker_box", "010_potted_meat_can", "077_rubiks_cube"}
        if needed <= set(by_model):
            break
        env.reset(seed=seed)
        names = base.object_names
        by_model = {base.object_specs[n].model_id: n for n in names}
    assert {"003_cracker_box", "010_potted_meat_can", "077_rubiks_cube"} <= set(by_model)
    bottom, middle, top = by_model["003_cracker_box"], by_model["010_potted_meat_can"], by_model["077_rubiks_cube"]
    others = [n for n in names if n not in (bottom, middle, top)]
    h = {n: base.object_specs[n].size[2] for n in names}
    place(base, bottom, [0.0, -0.15, h[bottom] / 2])
    place(base, middle, [0.0, -0.15, h[bottom] + h[middle] / 2 + 0.001])
    place(base, top, [0.0, -0.15, h[bottom] + h[middle] + h[top] / 2 + 0.002])
    a, b, c = others
    wa, wb = base.object_specs[a].size[1], base.object_specs[b].size[1]
    place(base, a, [0.05, 0.12, h[a] / 2 + 0.001])
    place(base, b, [0.05, 0.12 + (wa + wb) / 2 + 0.001, h[b] / 2 + 0.001])  # side by side, in contact
    place(base, c, [-0.30, 0.40, h[c] / 2 + 0.001])
    for _ in range(60):
        base.scene.step()
    s = base.symbolic_state()
    on = {x for x in s if x.relation.value == "On"}
    assert on == {On(middle, bottom), On(top, middle)}
    clear = {x.args[0] for x in s if x.relation.value == "Clear"}
    assert clear == {top, a, b, c}
    touching = {frozenset(x.args) for x in s if x.relation.value == "Touching"}
    assert touching == {frozenset((middle, bottom)), frozenset((top, middle)), frozenset((a, b))}
    env.close()


def test_wrist_camera_exists_for_each_robot():
    for robot in ("panda", "ur5"):
        env = gym.make("NeSySimpleStack-v1", robot_uids=robot, obs_mode="none", object_set="primitive")
        env.reset(seed=0)
        cams = env.unwrapped.capture([SCENE_CAMERA, WRIST_CAMERA])
        assert cams[WRIST_CAMERA].camera == WRIST_CAMERA and cams[WRIST_CAMERA].rgb.shape[-1] == 3
        env.close()


def test_episodes_start_at_the_agents_observe_keyframe():
    for robot in ("panda", "ur5"):
        env = gym.make("NeSySimpleStack-v1", robot_uids=robot, obs_mode="none", object_set="primitive",
                       robot_init_qpos_noise=0.0)
        env.reset(seed=0)
        agent = env.unwrapped.agent
        observe = agent.keyframes[OBSERVE_KEYFRAME]
        np.testing.assert_allclose(agent.robot.get_qpos()[0].numpy(), observe.qpos, atol=1e-6)
        np.testing.assert_allclose(agent.robot.pose.sp.p, observe.pose.p, atol=1e-6)
        assert "rest" in agent.keyframes  # ManiSkill's own keyframe is kept
        env.close()


def test_maniskill_wrappers_work(tmp_path):
    from mani_skill.utils.wrappers import CPUGymWrapper, RecordEpisode

    env = gym.make("NeSyClearStack-v1", obs_mode="state", render_mode="rgb_array", object_set="primitive")
    env = RecordEpisode(env, output_dir=str(tmp_path), save_video=True, save_trajectory=True, max_steps_per_video=5)
    env = CPUGymWrapper(env)
    obs, _ = env.reset(seed=0)
    assert isinstance(obs, np.ndarray) and obs.ndim == 1
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and isinstance(terminated, bool)
    env.close()
    assert list(tmp_path.glob("*.h5")) and list(tmp_path.glob("*.mp4"))


def test_maniskill_vector_wrapper_works_on_a_default_env():
    """ManiSkill 3.0.1's vector wrapper takes its gymnasium >= 1.1 path only where
    ``gym.__version__ > "1.0.0"``; on exactly 1.0.0 it calls ``VectorEnv.__init__`` with
    arguments and fails (the reason for the gymnasium pin in pyproject.toml)."""
    from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

    env = ManiSkillVectorEnv(gym.make("NeSySimpleStack-v1", num_objects=3, obs_mode="state"))
    obs, info = env.reset(seed=0)
    assert env.num_envs == 1 and obs.shape == (1, *env.single_observation_space.shape)
    obs, reward, terminated, truncated, info = env.step(torch.as_tensor(env.action_space.sample()))
    assert obs.shape[0] == reward.shape[0] == terminated.shape[0] == truncated.shape[0] == 1
    assert "success" in info
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot_uids": "fetch"}, r"unknown robot 'fetch'.*valid choices.*panda.*ur5"),
        ({"num_objects": 2}, "3 <= low <= high <= 10"),
        ({"num_objects": 11}, "3 <= low <= high <= 10"),
        ({"object_set": "lego"}, r"unknown object_set 'lego'.*valid choices.*ycb.*primitive.*auto"),
        ({"goal_template": "On(A,B), On(C,D), On(D,E)", "num_objects": 4}, "needs 5 objects"),
        ({"camera_size": 0}, r"camera_size must be a positive number of pixels, got 0"),
        ({"wrist_camera_size": -8}, r"wrist_camera_size must be a positive number of pixels, got -8"),
    ],
)
def test_bad_arguments_name_the_valid_choices(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("NeSySimpleStack-v1", **kwargs)


def test_primitive_set_without_ycb_installed(tmp_path):
    """With MS_ASSET_DIR pointing at an empty folder, 'auto' falls back with one warning."""
    code = (
        "import warnings, gymnasium as gym, nesy_maniskill\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    env = gym.make('NeSyDeepStack-v1', obs_mode='state_dict')\n"
        "    env.reset(seed=0)\n"
        "assert env.unwrapped.object_set == 'primitive', env.unwrapped.object_set\n"
        "msgs = [str(x.message) for x in w if 'YCB models not found' in str(x.message)]\n"
        "assert len(msgs) == 1, msgs\n"
        "env2 = gym.make('NeSyDeepStack-v1', obs_mode='state_dict', object_set='primitive'); env2.reset(seed=1)\n"
        "try:\n"
        "    gym.make('NeSyDeepStack-v1', object_set='ycb')\n"
        "except FileNotFoundError as e:\n"
        "    assert 'download_asset ycb' in str(e)\n"
        "else:\n"
        "    raise AssertionError('ycb without models must fail')\n"
        "print('ok')\n"
    )
    env = dict(os.environ, MS_ASSET_DIR=str(tmp_path), MS_SKIP_ASSET_DOWNLOAD_PROMPT="1")
    env.pop(FALLBACK_WARNED, None)  # as if no process above this one had warned
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")


def test_reset_option_sets_one_episodes_object_count():
    """``reset(options={"num_objects": ...})`` overrides the count for that episode only."""
    env = gym.make("NeSySimpleStack-v1", obs_mode="none", object_set="primitive", num_objects=(3, 4))
    u = env.unwrapped
    env.reset(seed=3, options={"num_objects": 9})
    assert len(u.object_names) == 9
    env.reset(seed=3, options={"num_objects": (6, 7)})
    assert 6 <= len(u.object_names) <= 7
    env.reset(seed=3)
    assert 3 <= len(u.object_names) <= 4
    with pytest.raises(ValueError, match="3 <= low <= high <= 10"):
        env.reset(seed=3, options={"num_objects": 12})
    env.close()
    deep = gym.make("NeSyDeepStack-v1", obs_mode="none", object_set="primitive")
    with pytest.raises(ValueError, match="needs at least 5 objects"):
        deep.reset(seed=0, options={"num_objects": (3, 4)})
    deep.close()


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_flatten_rgbd_wrapper_works_with_the_default_cameras(robot):
    """ManiSkill's FlattenRGBDObservationWrapper stacks every camera's image: the wrist
    camera must default to the scene camera's size (the robots' own hand cameras are 128 px)."""
    from mani_skill.utils.wrappers.flatten import FlattenRGBDObservationWrapper

    env = FlattenRGBDObservationWrapper(
        gym.make("NeSySimpleStack-v1", obs_mode="rgbd", robot_uids=robot, object_set="primitive"))
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (1, 224, 224, 6) and obs["depth"].shape == (1, 224, 224, 2)
    assert obs["state"].ndim == 2
    sizes = {uid: (s.config.width, s.config.height) for uid, s in env.unwrapped.scene.sensors.items()}
    assert sizes == {SCENE_CAMERA: (224, 224), WRIST_CAMERA: (224, 224)}
    env.close()
    small = gym.make("NeSySimpleStack-v1", obs_mode="none", robot_uids=robot, object_set="primitive",
                     wrist_camera_size=128, sensor_configs={WRIST_CAMERA: {"fov": 1.2}})
    wrist = small.unwrapped.scene.sensors[WRIST_CAMERA].config
    assert (wrist.width, wrist.height, wrist.fov) == (128, 128, 1.2)  # the caller's settings merged with ours
    assert small.unwrapped.scene.sensors[SCENE_CAMERA].config.width == 224
    small.close()


def test_missing_ycb_is_reported_once_per_run(tmp_path):
    """A process that inherits the 'already warned' mark (an eval worker) stays silent."""
    code = (
        "import os, warnings, gymnasium as gym, nesy_maniskill\n"
        "from nesy_maniskill.tasks.assets import FALLBACK_WARNED, resolve_object_set\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    assert resolve_object_set('auto') == 'primitive'\n"
        "print(sum('YCB models not found' in str(x.message) for x in w), os.environ.get(FALLBACK_WARNED))\n"
    )
    env = dict(os.environ, MS_ASSET_DIR=str(tmp_path), MS_SKIP_ASSET_DOWNLOAD_PROMPT="1")
    env.pop(FALLBACK_WARNED, None)
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert first.stdout.split() == ["1", "1"], first.stderr[-2000:]
    env[FALLBACK_WARNED] = "1"  # what a worker started by the warned process inherits
    worker = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert worker.stdout.split() == ["0", "1"], worker.stderr[-2000:]
