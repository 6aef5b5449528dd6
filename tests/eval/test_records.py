"""Stored first frames: compact, lossless where it matters, and read back as written."""

import numpy as np

from nesy_maniskill.eval.records import load_frame, save_frame
from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.objects import SPECS


def test_frame_round_trip_keeps_images_and_object_masks(tmp_path):
    rng = np.random.default_rng(0)
    seg = np.zeros((16, 16), dtype=np.int32)
    seg[2:6, 2:6], seg[8:12, 9:14] = 17, 23
    frame = PerceptionFrame(
        rgb=rng.integers(0, 255, (16, 16, 3), dtype=np.uint8), depth=rng.uniform(0.3, 1.2, (16, 16)).astype(np.float32),
        segmentation=seg, intrinsics=np.eye(3), cam2world=np.eye(4), object_names=("o0", "o1"), seg_ids=(23, 17),
    )
    path = save_frame(frame, tmp_path / "f" / "x.npz")
    got = load_frame(path)
    assert np.array_equal(got["rgb"], frame.rgb)
    assert np.allclose(got["depth"], frame.depth, atol=1e-3)  # float16 metres: sub-millimetre here
    assert got["names"] == ("o0", "o1")
    assert np.array_equal(got["instance"] == 1, seg == 23) and np.array_equal(got["instance"] == 2, seg == 17)
    assert not list((tmp_path / "f").glob("*.tmp*"))


def test_a_sensor_frame_is_stored_without_an_instance_map(tmp_path):
    """A sensor-only translator saw no segmentation, so none is stored for its figure."""
    rng = np.random.default_rng(1)
    models = sorted(SPECS)[:2]
    frame = SensorFrame(
        rgb=rng.integers(0, 255, (16, 16, 3), dtype=np.uint8), depth=rng.uniform(0.3, 1.2, (16, 16)).astype(np.float32),
        intrinsics=np.eye(3), cam2world=np.eye(4), object_names=("o0", "o1"),
        catalogue=tuple(SPECS[m] for m in models), robot=RobotBody(np.zeros(9), np.zeros((1, 3)), 0.008),
    )
    got = load_frame(save_frame(frame, tmp_path / "s.npz"))
    assert np.array_equal(got["rgb"], frame.rgb) and got["names"] == ("o0", "o1")
    assert got["instance"].shape == (16, 16) and not got["instance"].any()
