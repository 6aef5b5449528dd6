"""The learned translator's parts on constructed inputs: edge features, matching, shapes,
losses against their formulas, and one optimisation step on synthetic tensors."""

import math

import numpy as np
import pytest
import torch

from nesy_maniskill.perception.learned.config import LossConfig, ModelConfig
from nesy_maniskill.perception.learned.features import (
    EDGE_FEATURES,
    box_iou,
    edge_features,
    mask_points,
    match_slots,
    segmentation_boxes,
)
from nesy_maniskill.perception.learned.losses import (
    Targets,
    detection_loss,
    focal_loss,
    relation_loss,
    total_loss,
)
from nesy_maniskill.perception.learned.model import (
    PAIR_RELATIONS,
    RelationNet,
    forward_matched,
)

SMALL = ModelConfig(attn_dim=64, output_stride=16)


def test_eighteen_edge_features_by_hand():
    boxes = torch.tensor([[0.5, 0.5, 0.2, 0.1], [0.2, 0.1, 0.1, 0.2]])
    points = torch.tensor([[0.1, 0.2, 0.15], [0.1, -0.1, 0.05]])
    f = edge_features(boxes, points)
    assert f.shape == (2, 2, 18) and len(EDGE_FEATURES) == 18
    # the enclosing box of both spans x 0.15..0.6, y 0.0..0.55
    diag = math.hypot(0.45, 0.55)
    want = [
        0.3, 0.4, 0.5,  # dx, dy, dist2d
        0.2, 0.1, 0.1, 0.2,  # w_i, h_i, w_j, h_j
        math.log(2.0), math.log(0.5),  # log size ratios
        0.0, 3.0, 1.0, math.sqrt(10.0),  # 3D offsets in decimetres and their norm
        0.0,  # IoU: disjoint
        0.5 / diag,  # normalised centre distance
        0.8, 0.6,  # sin, cos of atan2(0.4, 0.3)
        math.atan2(1.0, 3.0),  # elevation: i is 1 dm higher, 3 dm away horizontally
    ]
    np.testing.assert_allclose(f[0, 1].numpy(), want, rtol=1e-5, atol=1e-6)
    back = f[1, 0].numpy()  # the reverse pair flips offsets, ratios, direction, elevation
    np.testing.assert_allclose(back[[0, 1, 9, 10, 11, 15, 16, 17]],
                               -np.array(want)[[0, 1, 9, 10, 11, 15, 16, 17]], atol=1e-6)
    np.testing.assert_allclose(back[[7, 8]], [math.log(0.5), math.log(2.0)], rtol=1e-5)


def test_box_iou_of_overlapping_boxes():
    a = torch.tensor([0.5, 0.5, 0.2, 0.2])
    b = torch.tensor([0.6, 0.5, 0.2, 0.2])
    assert float(box_iou(a, b)) == pytest.approx(1 / 3, rel=1e-5)
    assert float(box_iou(a, a)) == pytest.approx(1.0)


def test_segmentation_boxes_and_points():
    seg = np.zeros((10, 20), dtype=np.int32)
    seg[2:5, 4:10] = 7  # rows 2-4, columns 4-9
    seg[0, 0] = 3  # one pixel: below min_pixels=2
    boxes, counts = segmentation_boxes(seg, [7, 3, 9], min_pixels=2)
    np.testing.assert_allclose(boxes[0], [7 / 20, 3.5 / 10, 6 / 20, 3 / 10])
    assert counts.tolist() == [18, 1, 0]
    assert not boxes[1].any() and not boxes[2].any()
    depth = np.full((10, 20), 2.0, dtype=np.float32)
    k = np.array([[10.0, 0, 10], [0, 10.0, 5], [0, 0, 1]])
    pts = mask_points(depth, seg, [7, 9], k, np.eye(4), min_pixels=2)
    # median pixel centre (7, 3.5) -> camera x = (7 - 10) / 10 * 2, y = (3.5 - 5) / 10 * 2
    np.testing.assert_allclose(pts[0], [-0.6, -0.3, 2.0], atol=1e-9)
    assert np.isnan(pts[1]).all()


def test_matching_follows_overlap_and_needs_enough_slots():
    pred = np.array([[0.8, 0.8, 0.1, 0.1], [0.2, 0.2, 0.1, 0.1], [0.5, 0.5, 0.3, 0.3]])
    target = np.array([[0.21, 0.2, 0.1, 0.1], [0.5, 0.52, 0.3, 0.3]])
    assert match_slots(pred, target).tolist() == [1, 2]
    with pytest.raises(ValueError, match="query slots"):
        match_slots(pred[:1], target)


def test_shapes_of_detection_and_relations():
    torch.manual_seed(0)
    model = RelationNet(SMALL).eval()
    images = torch.randint(0, 256, (2, 3, 64, 64), dtype=torch.uint8)
    with torch.no_grad():
        slots, boxes, obj = model.detect(images)
    assert slots.shape == (2, 10, 512) and boxes.shape == (2, 10, 4) and obj.shape == (2, 10)
    assert float(boxes.min()) >= 0 and float(boxes.max()) <= 1
    valid = torch.tensor([[True, True, True, False], [True, True, False, False]])
    target = torch.rand(2, 4, 4) * 0.3 + 0.2
    out = forward_matched(model, images, target, valid, torch.randn(2, 4, 3) * 0.1)
    assert out.pair_logits.shape == (2, 4, 4, len(PAIR_RELATIONS))
    assert out.clear_logits.shape == (2, 4)
    assert len(set(out.slots[0, :3].tolist())) == 3  # distinct slots per image


def test_focal_loss_matches_its_formula():
    z = torch.tensor([-3.0, -0.5, 0.0, 0.7, 4.0])
    y = torch.tensor([0.0, 1.0, 1.0, 0.0, 1.0])
    p = torch.sigmoid(z)
    p_t = torch.where(y > 0, p, 1 - p)
    want = -0.5 * (1 - p_t) ** 2 * torch.log(p_t)
    torch.testing.assert_close(focal_loss(z, y, gamma=2.0, alpha=0.5), want)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(z, y, reduction="none")
    torch.testing.assert_close(focal_loss(z, y, gamma=0.0, alpha=1.0), bce)


def _targets(valid, num_objects, pairs=None, clear=None, boxes=None):
    b, m = valid.shape
    return Targets(
        boxes=torch.rand(b, m, 4) if boxes is None else boxes,
        valid=valid,
        pairs=torch.zeros(b, m, m, 4) if pairs is None else pairs,
        clear=torch.zeros(b, m) if clear is None else clear,
        num_objects=torch.tensor(num_objects),
    )


def test_relation_loss_weights_by_hand():
    # two seen objects (of three slots), all logits 0: every atom's focal loss is
    # 0.25 log 2; On weighs 2, the (small) scene 2; 2 ordered pairs x 4 + 2 Clear atoms
    valid = torch.tensor([[True, True, False]])
    t = _targets(valid, [3])
    loss = relation_loss(torch.zeros(1, 3, 3, 4), torch.zeros(1, 3), t, LossConfig())
    per_atom = 0.25 * math.log(2.0)
    assert float(loss) == pytest.approx(per_atom * (2 * (2 + 1 + 1 + 1) * 2 + 2 * 2) / 10)
    big = _targets(valid, [7])  # 7 objects in the scene: no scene weight
    loss = relation_loss(torch.zeros(1, 3, 3, 4), torch.zeros(1, 3), big, LossConfig())
    assert float(loss) == pytest.approx(per_atom * (2 * (2 + 1 + 1 + 1) + 2) / 10)


def test_detection_loss_is_zero_for_perfect_matched_predictions():
    valid = torch.tensor([[True, True, False]])
    target = torch.tensor([[[0.3, 0.3, 0.1, 0.1], [0.6, 0.5, 0.2, 0.1], [0.0, 0.0, 0.0, 0.0]]])
    slots = torch.tensor([[4, 1, 0]])  # object 0 -> slot 4, object 1 -> slot 1, padding
    pred = torch.rand(1, 10, 4)
    pred[0, 4], pred[0, 1] = target[0, 0], target[0, 1]
    obj = torch.full((1, 10), -30.0)
    obj[0, [1, 4]] = 30.0
    assert float(detection_loss(pred, obj, slots, _targets(valid, [3], boxes=target))) < 1e-6
    obj[0, 0] = 30.0  # the padding object's slot 0 is not an object
    assert float(detection_loss(pred, obj, slots, _targets(valid, [3], boxes=target))) > 1.0


def test_one_training_step_lowers_the_loss():
    torch.manual_seed(0)
    model = RelationNet(SMALL)
    images = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    valid = torch.tensor([[True] * 3 + [False]] * 4)
    boxes = torch.rand(4, 4, 4) * 0.4 + 0.1
    pairs = (torch.rand(4, 4, 4, 4) > 0.7).float()
    t = _targets(valid, [3, 3, 3, 3], pairs=pairs, clear=(torch.rand(4, 4) > 0.5).float(), boxes=boxes)
    points = torch.randn(4, 4, 3) * 0.1
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def loss_now():
        out = forward_matched(model, images, t.boxes, t.valid, points)
        det = detection_loss(out.boxes, out.objectness, out.slots, t)
        return total_loss(det, relation_loss(out.pair_logits, out.clear_logits, t))

    with torch.no_grad():
        before = loss_now()
    for _ in range(5):
        opt.zero_grad()
        loss = loss_now()
        loss.backward()
        opt.step()
    with torch.no_grad():
        after = loss_now()
    assert float(after) < 0.9 * float(before)


def test_bad_model_settings_are_refused():
    with pytest.raises(ValueError, match="divisible"):
        ModelConfig(attn_dim=100)
    with pytest.raises(ValueError, match="output_stride"):
        ModelConfig(output_stride=8)
    with pytest.raises(ValueError, match="unknown model setting"):
        ModelConfig.from_dict({"attn_dim": 64, "depth": 3})
