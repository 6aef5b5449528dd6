"""learned-rgbd's parts on synthetic data: foreground grid, box points, assignment, network."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nesy_maniskill.perception.learned.config import LossConfig, ModelConfig
from nesy_maniskill.perception.learned.dataset import GenerationConfig
from nesy_maniskill.perception.learned.losses import Targets, detection_loss, relation_loss
from nesy_maniskill.perception.learned.sensor_checkpoint import IdentityCalibration
from nesy_maniskill.perception.learned.sensor_features import (
    GRID,
    NUM_DESCRIPTORS,
    TABLE_MARGIN,
    box_points,
    box_stats,
    foreground_grid,
    table_height,
)
from nesy_maniskill.perception.learned.sensor_model import (
    MODEL_IDS,
    SensorRelationNet,
    assign_queries,
    catalogue_indices,
    forward_train,
    identity_loss,
)
from nesy_maniskill.perception.learned.sensor_translator import platt
from nesy_maniskill.tasks.capture import RobotBody

H = W = 224
F = 200.0  # focal length (px)


def _scene():
    """A camera 1 m above a table at z = 0 looking straight down; a 10 cm tall object in
    the image's left half (rows 80-140, cols 40-100) and the robot's 20 cm tall arm
    segment in its right half (rows 80-140, cols 130-190)."""
    k = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]])
    cam2world = np.eye(4)
    cam2world[:3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV z forward = world down
    cam2world[:3, 3] = (0.0, 0.0, 1.0)
    depth = np.full((H, W), 1.0, dtype=np.float32)
    depth[80:140, 40:100] = 0.9
    depth[80:140, 130:190] = 0.8
    rows, cols = np.mgrid[80:140, 130:190]
    z = 0.8
    arm = np.stack([(cols + 0.5 - W / 2) / F * z, -((rows + 0.5 - H / 2) / F * z),
                    np.full(rows.shape, 0.2)], -1).reshape(-1, 3)
    robot = RobotBody(qpos=np.zeros(9), points=arm[::3], spacing=0.008)
    rgb = np.full((H, W, 3), 128, dtype=np.uint8)
    rgb[80:140, 40:100] = (200, 30, 30)  # a red object
    return rgb, depth, k, cam2world, robot


def test_table_height_is_the_mode_of_heights():
    rng = np.random.default_rng(0)
    z = np.concatenate([rng.normal(0.0, 0.001, 5000), rng.uniform(0.02, 0.2, 2000), [-0.9] * 800])
    assert abs(table_height(z)) < 0.002
    assert table_height(np.array([])) == 0.0


def test_foreground_excludes_table_and_robot_points():
    rgb, depth, k, cam2world, robot = _scene()
    grid = foreground_grid(rgb, depth, k, cam2world, robot)
    assert grid.mask.shape == (GRID, GRID) and grid.points.shape == (GRID, GRID, 3)
    assert abs(grid.table_z) < 0.002
    fg = grid.points[grid.mask]
    assert len(fg) > 100
    np.testing.assert_allclose(fg[:, 2], 0.1, atol=1e-6)  # only the object's top: no table, no arm
    assert (grid.points[~grid.mask][:, 2] < TABLE_MARGIN).sum() > 0.5 * (~grid.mask).sum()
    # a box over the object, the arm and the table: its point is the object's
    both = np.array([[0.5, 0.5, 0.9, 0.5]])
    pts, counts = box_points(grid, both)
    assert counts[0] == len(fg)
    assert pts[0, 2] == pytest.approx(0.1) and pts[0, 0] < 0
    desc = box_stats(grid, both).descriptors[0]  # the object's colour and its 1 dm height
    assert len(desc) == NUM_DESCRIPTORS
    np.testing.assert_allclose(desc[:6], [200 / 255, 30 / 255, 30 / 255, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(desc[6:8], 1.0, atol=0.03)
    assert 2.0 < desc[8] < 2.3 and 2.0 < desc[9] < 2.3  # 60 px at 0.9 m, f 200 px: 2.7 dm; p10-p90
    # with the arm's points elsewhere, the arm is foreground and drags the box's point
    far = RobotBody(qpos=np.zeros(9), points=robot.points + [0, 0, 5.0], spacing=0.008)
    grid_arm = foreground_grid(rgb, depth, k, cam2world, far)
    assert (grid_arm.points[grid_arm.mask][:, 2] > 0.15).sum() > 100
    assert box_points(grid_arm, both)[0][0, 0] > pts[0, 0] + 0.05
    # a box over bare table has no point
    table_only = np.array([[0.5, 0.9, 0.2, 0.1]])
    pts, counts = box_points(grid, table_only)
    assert counts[0] == 0 and np.isnan(pts[0]).all()
    # a degenerate box has none either
    degenerate = box_stats(grid, np.array([[0.3, 0.3, 0.0, 0.0]]))
    assert np.isnan(degenerate.points).all() and not degenerate.descriptors.any()


def test_assignment_is_one_to_one_and_restricted_to_the_episode():
    episode = catalogue_indices([MODEL_IDS[2], MODEL_IDS[5]])
    id_prob = np.full((3, len(MODEL_IDS)), 0.01)
    id_prob[0, 2] = 0.9  # query 0: model 2
    id_prob[1, 7] = 0.8  # query 1: mostly a model not in the episode, else model 5
    id_prob[1, 5] = 0.15
    id_prob[2, 2] = 0.6  # query 2: model 2 too, but less sure and less object-like
    id_prob /= id_prob.sum(1, keepdims=True)
    a = assign_queries(np.array([0.9, 0.8, 0.3]), id_prob, episode)
    assert a.query.tolist() == [0, 1]
    p1 = id_prob[1, 5] / (id_prob[1, 2] + id_prob[1, 5])
    assert a.score[1] == pytest.approx(0.8 * p1)  # renormalised over the episode's models
    more = assign_queries(np.array([0.9]), id_prob[:1], episode)  # fewer queries than objects
    assert more.query.tolist() == [0, -1] and more.score[1] == 0.0
    with pytest.raises(ValueError, match="not in the catalogue"):
        catalogue_indices(["nope"])


def test_platt_calibration_is_monotone_and_identity_at_defaults():
    s = np.array([0.1, 0.5, 0.9])
    np.testing.assert_allclose(platt(s, IdentityCalibration()), s)
    q = platt(s, IdentityCalibration(2.0, -1.0))
    assert np.all(np.diff(q) > 0) and q[1] == pytest.approx(1 / (1 + np.e))


def test_forward_train_losses_and_backward_on_tiny_tensors():
    torch.manual_seed(0)
    model = SensorRelationNet(ModelConfig(num_queries=4, attn_dim=16, gnn_hidden=16, det_hidden=16, cls_hidden=8))
    images = torch.randint(0, 255, (2, 3, 64, 64), dtype=torch.uint8)
    m = 3
    boxes = torch.tensor([[[0.3, 0.4, 0.2, 0.2], [0.7, 0.6, 0.2, 0.3], [0, 0, 0, 0]]] * 2)
    valid = torch.tensor([[True, True, False], [True, True, False]])
    ids = torch.tensor([[1, 4, 0], [3, 9, 0]])
    grid = foreground_grid(*_scene())
    out = forward_train(model, model.features(images), boxes, ids, valid, [grid, grid])
    assert out.slots.shape == (2, m) and len(set(out.slots[0, :2].tolist())) == 2
    assert out.pair_logits.shape == (2, m, m, 4) and out.id_logits.shape == (2, 4, len(MODEL_IDS))
    assert not out.rel_valid[:, 2].any()  # padding never relates
    targets = Targets(boxes, valid, torch.zeros(2, m, m, 4), torch.ones(2, m), torch.tensor([2, 2]))
    loss = (detection_loss(out.boxes, out.objectness, out.slots, targets)
            + relation_loss(out.pair_logits, out.clear_logits, targets, LossConfig())
            + identity_loss(out.id_logits, out.slots, ids, valid))
    assert torch.isfinite(loss)
    loss.backward()
    assert model.identity_head[0].weight.grad.abs().sum() > 0


def test_generation_config_sensor_settings():
    assert "sensor" not in GenerationConfig().to_dict()  # old data sets keep comparing equal
    d = GenerationConfig(sensor="noisy", domain_randomization=True).to_dict()
    assert d["sensor"] == "noisy" and d["domain_randomization"] is True
    assert GenerationConfig.from_dict(d) == GenerationConfig(sensor="noisy", domain_randomization=True)
    with pytest.raises(ValueError, match=r"unknown sensor 'kinect'; valid choices: \['ideal', 'noisy'"):
        GenerationConfig(sensor="kinect")
