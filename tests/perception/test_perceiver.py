"""The Perceiver: one call, one Percept carrying everything that call produced."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nesy_maniskill.perception import (
    SCENE_CAMERA,
    WRIST_CAMERA,
    Perceiver,
    Percept,
    SensorNoise,
    fuse_view,
)
from nesy_maniskill.symbolic.mrf import BPReport
from nesy_maniskill.tasks.sensors import sensor_model


def test_a_percept_carries_its_frame_evidence_report_and_timings(primitive_env):
    perceiver = Perceiver(primitive_env, "geometric", seed=0)
    primitive_env.reset(seed=4)
    perceiver.reseed(4)
    percept = perceiver.perceive()
    assert isinstance(percept, Percept) and percept.camera == SCENE_CAMERA == percept.frame.camera
    base = primitive_env.unwrapped
    assert percept.belief.objects == base.object_names == percept.frame.object_names
    assert percept.frame.env is None  # the geometric translator is not handed the simulator
    assert isinstance(percept.mrf, BPReport) and percept.translator == "geometric"
    assert percept.evidence.objects == percept.belief.objects and percept.evidence is not percept.belief
    assert percept.ms_capture > 0 and percept.ms_translate > 0 and percept.ms_mrf > 0
    assert percept.ms_total == pytest.approx(percept.ms_capture + percept.ms_translate + percept.ms_mrf)
    assert set(percept.as_dict()) == {"translator", "camera", "ms_capture", "ms_translate", "ms_mrf", "mrf", "evidence"}
    # the frame is the noisy one the translator saw: a second call draws new noise
    again = perceiver.perceive()
    assert not np.array_equal(again.frame.depth, percept.frame.depth)
    # reseeding with the episode's seed repeats the noise exactly
    perceiver.reseed(4)
    np.testing.assert_array_equal(perceiver.perceive().frame.depth, percept.frame.depth)


def test_look_closer_fuses_a_given_wrist_capture_into_the_given_belief(primitive_env):
    perceiver = Perceiver(primitive_env, "geometric", noise=SensorNoise(), seed=0)
    primitive_env.reset(seed=4)
    before = perceiver.perceive().belief
    capture = primitive_env.unwrapped.capture((WRIST_CAMERA,))[WRIST_CAMERA]
    closer = perceiver.look_closer(before, capture)
    assert closer.camera == WRIST_CAMERA and closer.mrf is None  # a view to fuse is not MRF-refined
    view = perceiver.view(WRIST_CAMERA, capture)  # noiseless and deterministic: the same view again
    for rel, p in view.belief.probs.items():
        np.testing.assert_array_equal(closer.evidence.probs[rel], p)
    for rel, p in fuse_view(before, view.belief).probs.items():
        np.testing.assert_array_equal(closer.belief.probs[rel], p)
    scene = primitive_env.unwrapped.capture((SCENE_CAMERA,))[SCENE_CAMERA]
    with pytest.raises(ValueError, match="look_closer fuses a 'hand_camera' view"):
        perceiver.look_closer(before, scene)


def test_bad_arguments_are_refused(primitive_env):
    with pytest.raises(ValueError, match=r"unknown camera 'top'.*base_camera"):
        Perceiver(primitive_env, camera="top")
    with pytest.raises(TypeError, match="noise must be a SensorNoise"):
        Perceiver(primitive_env, noise=0.1)
    with pytest.raises(TypeError, match="translator must be"):
        Perceiver(primitive_env, translator=3)


def test_the_stand_in_noise_goes_on_exact_renders_only(primitive_env):
    """The capture names its sensor model; a real one's images reach the translator as delivered."""
    perceiver = Perceiver(primitive_env, "geometric", seed=0)
    primitive_env.reset(seed=4)
    capture = primitive_env.unwrapped.capture((SCENE_CAMERA,))[SCENE_CAMERA]
    assert capture.sensor.exact
    assert not np.array_equal(perceiver.frame(SCENE_CAMERA, capture).depth, capture.depth)
    delivered = dataclasses.replace(capture, sensor=sensor_model("noisy"))
    np.testing.assert_array_equal(perceiver.frame(SCENE_CAMERA, delivered).depth, capture.depth)
