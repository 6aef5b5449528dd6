"""The sensor-only frame: what it carries, what it cannot carry, and who is handed it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from nesy_maniskill.perception.base import SCENE_CAMERA, PerceptionFrame, Translator
from nesy_maniskill.perception.geometry import backproject_pixels
from nesy_maniskill.perception.noise import SensorNoise
from nesy_maniskill.perception.perceiver import Perceiver
from nesy_maniskill.perception.sensing import SensorFrame, sensor_frame
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, SymbolicState
from nesy_maniskill.tasks.capture import RobotBody


@pytest.fixture(scope="module")
def capture(primitive_env):
    primitive_env.reset(seed=3)
    return primitive_env.unwrapped.capture((SCENE_CAMERA,))[SCENE_CAMERA]


def test_a_sensor_frame_has_no_segmentation_poses_or_env(primitive_env, capture):
    base = primitive_env.unwrapped
    frame = sensor_frame(primitive_env, capture)
    assert not any(hasattr(frame, a) for a in ("segmentation", "seg_ids", "env"))
    assert frame.object_names == base.object_names
    assert [s.model_id for s in frame.catalogue] == [base.object_specs[n].model_id for n in base.object_names]
    assert {s.looks for s in frame.catalogue} == {"primitive"}  # what the robot is told it will see
    fields = dict(
        rgb=capture.rgb, depth=capture.depth, intrinsics=capture.intrinsics,
        cam2world=capture.cam2world, object_names=base.object_names,
        catalogue=base.catalogue(), robot=capture.robot,
    )
    SensorFrame(**fields)
    with pytest.raises(TypeError, match="segmentation"):
        SensorFrame(**fields, segmentation=capture.segmentation)
    with pytest.raises(TypeError, match="env"):
        SensorFrame(**fields, env=base)
    with pytest.raises(ValueError, match="catalogue"):
        SensorFrame(**{**fields, "catalogue": base.catalogue()[:-1]})


def test_the_robot_body_covers_the_robot_in_the_image(primitive_env, capture):
    """The surface posed by forward kinematics lies on the pixels the simulator says are
    the robot's: a mask from it removes the arm (the segmentation is read only to check)."""
    base = primitive_env.unwrapped
    body = capture.robot
    assert isinstance(body, RobotBody) and body.points.shape[1] == 3
    np.testing.assert_allclose(body.qpos, base.agent.robot.get_qpos()[0].numpy(), atol=1e-6)
    links = {int(link.per_scene_id[0]) for link in base.agent.robot.get_links()}
    on_robot = np.isin(capture.segmentation, list(links)) & (capture.depth > 0)
    assert on_robot.sum() > 50, "the arm should be in the scene camera's view"
    rows, cols = np.nonzero(on_robot)
    pts = backproject_pixels(rows, cols, capture.depth[on_robot], capture.intrinsics, capture.cam2world)
    dist, _ = cKDTree(body.points).query(pts)
    assert np.mean(dist < 3 * body.spacing) > 0.95


class _Recorder(Translator):
    """A sensor-only translator that only records what it is handed."""

    name = "recorder"
    privileged = False

    def __init__(self) -> None:
        self.frames: list[object] = []

    def translate(self, frame):
        self.frames.append(frame)
        return ProbabilisticSymbolicState.from_state(
            SymbolicState(frame.object_names, frozenset()), 0.5, 0.5
        )


def test_the_perceiver_hands_sensor_only_translators_a_sensor_frame(primitive_env):
    recorder = _Recorder()
    percept = Perceiver(primitive_env, recorder, seed=0).perceive()
    assert isinstance(recorder.frames[-1], SensorFrame) and percept.frame is recorder.frames[-1]
    privileged = Perceiver(primitive_env, "geometric", seed=0).perceive()
    assert isinstance(privileged.frame, PerceptionFrame) and privileged.frame.env is None


@pytest.mark.ycb
def test_look_closer_runs_the_sensor_only_pipeline_on_the_wrist_view(ycb_rgbd_env):
    from nesy_maniskill.perception.base import WRIST_CAMERA
    from nesy_maniskill.perception.perceiver import fuse_view

    ycb_rgbd_env.reset(seed=5)
    perceiver = Perceiver(ycb_rgbd_env, "rgbd", noise=SensorNoise(), seed=0)  # deterministic views
    before = perceiver.perceive().belief
    capture = ycb_rgbd_env.unwrapped.capture((WRIST_CAMERA,))[WRIST_CAMERA]
    closer = perceiver.look_closer(before, capture)
    assert isinstance(closer.frame, SensorFrame) and closer.frame.camera == WRIST_CAMERA
    assert closer.frame.robot is capture.robot  # masked with the body as it was at the view
    view = perceiver.view(WRIST_CAMERA, capture)
    assert view.belief.estimates, "the wrist view at the observe pose sees the objects"
    for rel, p in fuse_view(before, view.belief).probs.items():
        np.testing.assert_allclose(closer.belief.probs[rel], p)
