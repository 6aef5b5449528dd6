"""EnvConfig, the world an episode runs in, and make_env, the one way to build its env."""

from __future__ import annotations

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
