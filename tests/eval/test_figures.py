"""The pipeline figure on a stored first frame: what it draws for a sensor-only translator,
which sees no segmentation, and how it explains the perceiver's stand-in depth noise."""

import numpy as np

from nesy_maniskill.eval import figures
from nesy_maniskill.eval.records import load_frame, save_frame
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import ObjectEstimate, ProbabilisticSymbolicState, SymbolicState
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.objects import SPECS

SIZE, F = 64, 60.0
# a camera 1 m above the table looking straight down (OpenCV axes: x right, y down, z forward)
CAM2WORLD = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1.0]])
INTRINSICS = np.array([[F, 0, SIZE / 2], [0, F, SIZE / 2], [0, 0, 1.0]])


def _sensor_frame(tmp_path):
    rng = np.random.default_rng(0)
    models = sorted(SPECS)[:2]
    frame = SensorFrame(
        rgb=rng.integers(0, 255, (SIZE, SIZE, 3), dtype=np.uint8),
        depth=rng.uniform(0.9, 1.0, (SIZE, SIZE)).astype(np.float32), intrinsics=INTRINSICS,
        cam2world=CAM2WORLD, object_names=("o0", "o1"), catalogue=tuple(SPECS[m] for m in models),
        robot=RobotBody(np.zeros(9), np.zeros((1, 3)), 0.008),
    )
    estimates = {"o0": ObjectEstimate("o0", (0.0, 0.0, 0.05), (0.1, 0.1, 0.1), 0.3),
                 "o1": ObjectEstimate("o1", (0.2, 0.1, 0.03), (0.06, 0.04, 0.06))}
    return save_frame(frame, tmp_path / "first.npz", estimates, (2.0, 0.002, 0.01))


def test_a_stored_sensor_frame_keeps_the_calibration_the_estimates_and_the_added_noise(tmp_path):
    got = load_frame(_sensor_frame(tmp_path))
    assert not got["instance"].any()
    np.testing.assert_array_equal(got["cam2world"], CAM2WORLD)
    np.testing.assert_array_equal(got["intrinsics"], INTRINSICS)
    assert set(got["estimates"]) == {"o0", "o1"}
    centre, size, yaw = got["estimates"]["o0"]
    np.testing.assert_allclose(centre, (0.0, 0.0, 0.05), atol=1e-6)
    np.testing.assert_allclose(size, (0.1, 0.1, 0.1), atol=1e-6)
    assert abs(yaw - 0.3) < 1e-6 and got["added_noise"] == (2.0, 0.002, 0.01)


def test_the_pipeline_figure_draws_what_a_sensor_only_translator_found(tmp_path, monkeypatch):
    kept = []
    monkeypatch.setattr(figures.plt, "close", kept.append)  # keep the figure to look at it
    truth = SymbolicState.from_atoms(("o0", "o1"), [])
    belief = ProbabilisticSymbolicState.from_state(truth, p_true=0.8, p_false=0.2)
    decisions = [{"action": "pick(o1)", "outcome": "ok", "info": {"plan": ["pick(o1)"]}}]
    path = figures.pipeline(load_frame(_sensor_frame(tmp_path)), belief, truth, decisions, "t", tmp_path / "p.png")
    assert path.is_file() and path.stat().st_size > 0
    (fig,) = kept
    depth, found = fig.axes[1], fig.axes[3]  # axes[2] is the depth panel's colour bar
    assert "stand-in sensor noise" in depth.get_title() and "2 mm" in depth.get_title()
    assert "sensor-only translator found" in found.get_title()
    assert len(found.lines) == 2 * 12  # every edge of both estimated boxes
    assert {t.get_text() for t in found.texts} == {"o0", "o1"}
    # o0 stands under the camera: its box is drawn around the image centre
    xs = np.concatenate([line.get_xdata() for line in found.lines[:12]])
    ys = np.concatenate([line.get_ydata() for line in found.lines[:12]])
    assert abs(xs.mean() - SIZE / 2) < 1 and abs(ys.mean() - SIZE / 2) < 1
    assert 0 <= xs.min() and xs.max() < SIZE and 0 <= ys.min() and ys.max() < SIZE
