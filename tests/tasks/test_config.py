"""EnvConfig, the world an episode runs in, and make_env, the one way to build its env."""

from __future__ import annotations

import logging
import warnings

import pytest

from nesy_maniskill.errors import UserError
from nesy_maniskill.tasks.config import (
    DEFAULT_CAMERA_SIZE,
    ROBOTS,
    EnvConfig,
    EnvConfigError,
    make_env,
)
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR


def test_defaults_are_the_envs_own():
    world = EnvConfig("simple_stack")
    assert (world.robot, world.object_set, world.sensor, world.camera_size) == ("panda", "auto", DEFAULT_SENSOR, 224)
    assert world.check() is world and DEFAULT_CAMERA_SIZE == 224
    assert EnvConfig("deep_stack", num_objects=[4, 7]).num_objects == (4, 7)  # as YAML writes a range
    assert hash(EnvConfig("deep_stack", num_objects=[4, 7])) == hash(EnvConfig("deep_stack", num_objects=(4, 7)))


@pytest.mark.parametrize(("changes", "message"), [
    ({"task": "tower"}, r"unknown task 'tower'; valid choices: \['simple_stack', 'deep_stack', 'clear_stack'\]"),
    ({"robot": "kuka"}, rf"unknown robot 'kuka'; valid choices: {list(ROBOTS)}".replace("[", r"\[").replace("]", r"\]")),
    ({"object_set": "lego"}, r"unknown object_set 'lego'; valid choices: \['ycb', 'primitive', 'auto'\]"),
    ({"sensor": "kinect"}, r"unknown sensor 'kinect'; valid choices: \['ideal', 'noisy', 'stereo'\]"),
    ({"domain_randomization": "yes"}, "domain_randomization must be True or False"),
    ({"camera_size": 0}, "camera_size must be a positive number of pixels"),
    ({"wrist_camera_size": 1.5}, "wrist_camera_size must be a positive number of pixels"),
    ({"num_objects": 12}, "outside the valid range"),
    ({"num_objects": 3, "goal_template": "On(A,B), On(C,D)"}, "needs 4 objects, num_objects allows 3"),
    ({"goal_template": "Near(A,B)"}, "Near"),
])
def test_a_world_that_cannot_be_built_fails_in_one_line_naming_the_choices(changes, message):
    with pytest.raises(EnvConfigError, match=message) as error:
        EnvConfig(**{"task": "simple_stack", **changes}).check()
    assert isinstance(error.value, UserError) and "\n" not in str(error.value)


def test_make_env_keeps_the_world_out_of_the_call_site_arguments():
    with pytest.raises(TypeError, match=r"\['sensor'\] belong to the EnvConfig"):
        make_env(EnvConfig("simple_stack"), sensor="noisy")


def test_make_env_builds_the_configs_world_on_the_cpu_without_a_render_device_warning():
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    mani_skill_logger = logging.getLogger("mani_skill ")  # ManiSkill's own, not propagated
    handler = Keep()
    mani_skill_logger.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            env = make_env(EnvConfig("deep_stack", object_set="primitive", num_objects=(5, 6), camera_size=64,
                                     wrist_camera_size=48), obs_mode="none")
    finally:
        mani_skill_logger.removeHandler(handler)
    try:
        said = [r.getMessage() for r in records] + [str(w.message) for w in caught]
        assert not [m for m in said if "render device" in m or "Rendering might be disabled" in m], said
        base = env.unwrapped
        assert (base.TASK_NAME, base.num_objects_range, base.camera_size, base.wrist_camera_size) == (
            "deep_stack", (5, 6), 64, 48)
        assert base.sensor.name == DEFAULT_SENSOR and base.object_set == "primitive"
        env.reset(seed=0)
        assert base.capture()["base_camera"].rgb.shape == (64, 64, 3)  # it renders
    finally:
        env.close()
