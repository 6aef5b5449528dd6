"""``reset(seed=s)`` gives the same observation and state dict whatever the process ran before.

Like ManiSkill's ``test_env_seeded_reset`` (two resets with one seed agree), plus resets
after another seeded episode with random actions (also a long one that knocks objects
about: a failed episode) and after another task in the same process. Primitive objects
keep the module quick and free of optional assets. Observations must agree to 1e-5
(0.01 mm, quaternion units alike); the state dict, which also holds the velocities of
objects still settling, to 1e-2. Before the pool was parked out of contact each reset,
Deep Stack differed by 3.6e-4 in its observation and Clear Stack by 0.12 in its state.
"""

import gymnasium as gym
import numpy as np
import pytest
from mani_skill.utils import common

import nesy_maniskill  # noqa: F401
from nesy_maniskill.tasks import TASKS

ROBOTS = ("panda", "ur5")
SEEDS = (2000, 5)
OBS_ATOL = 1e-5
STATE_ATOL = 1e-2


def _flat(tree) -> np.ndarray:
    return common.flatten_state_dict(tree, use_torch=True).double().cpu().numpy().ravel()


def _reset(env, seed: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    return _flat(obs), _flat(env.unwrapped.get_state_dict())


def _run_episode(env, seed: int, steps: int) -> None:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(steps):
        env.step(env.action_space.sample())


def _assert_same(got: tuple[np.ndarray, np.ndarray], ref: tuple[np.ndarray, np.ndarray], what: str) -> None:
    obs_diff = float(np.abs(got[0] - ref[0]).max())
    state_diff = float(np.abs(got[1] - ref[1]).max())
    assert obs_diff <= OBS_ATOL, f"{what}: observation differs by {obs_diff:.3g}"
    assert state_diff <= STATE_ATOL, f"{what}: state dict differs by {state_diff:.3g}"


def _make(task: str, robot: str):
    return gym.make(TASKS[task], robot_uids=robot, obs_mode="state_dict", object_set="primitive")


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("task", list(TASKS))
def test_seeded_reset_ignores_history(task, robot):
    env = _make(task, robot)
    try:
        for seed in SEEDS:
            ref = _reset(env, seed)
            _assert_same(_reset(env, seed), ref, f"{task}/{robot} seed {seed} twice")
            _run_episode(env, seed + 1, 20)
            _assert_same(_reset(env, seed), ref, f"{task}/{robot} seed {seed} after seed {seed + 1}")
            _run_episode(env, seed + 2, 60)
            _assert_same(_reset(env, seed), ref, f"{task}/{robot} seed {seed} after a long episode")
    finally:
        env.close()


def test_seeded_reset_ignores_another_task_in_the_process():
    deep, clear = _make("deep_stack", "panda"), _make("clear_stack", "panda")
    try:
        ref = _reset(deep, 2000)
        _run_episode(clear, 3, 30)
        _assert_same(_reset(deep, 2000), ref, "deep_stack seed 2000 after a clear_stack episode")
    finally:
        deep.close()
        clear.close()
