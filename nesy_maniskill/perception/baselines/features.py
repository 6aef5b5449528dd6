"""The object proposals and features the learned baselines read: the ``rgbd`` detector's.

Why this detector. The paper's baselines (LTN, PrediNet, NS-VQA) each sit on some object
detector; to give them full strength they get the best sensor-only one we have, the
``rgbd`` translator's segments (RANSAC table, arm masked by its own kinematics, cut by
catalogue heights and colour), its calibrated identity classifier and the soft
segment-object assignment ``Q`` (:meth:`RGBDTranslator.evidence`). The baselines then
*learn* the relations from the same evidence ``rgbd`` reasons over geometrically, so a
difference between them is the relational reasoning, not the detector.

Object ``j`` is seen when its assignment mass ``sum_s Q[s, j]`` reaches ``rgbd``'s
``seen_mass``; it is then described by its most probable segment ``s``:

* geometry (10): box centre x, y, bottom and top above the table, height, footprint
  long and short side, ``cos 2 yaw``, ``sin 2 yaw`` (a box's yaw is modulo 180 deg),
  visibility;
* the box's stds (3): ``sigma_xy``, ``sigma_top``, ``sigma_bottom``;
* appearance (41): the identity classifier's colour and shape features of the segment;
* naming (2): ``Q[s, j]`` and the object's total mass;
* the catalogue entry (14): one-hot of its model among the 11, its rest-frame size.

An unseen object has no features (its row is zero and ``seen`` False): the translators
give 0.5 for its atoms, as every sensor-only translator does. The very same function
builds the training arrays from stored scenes and runs on the robot; ground truth only
ever makes the labels (:mod:`.data`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from nesy_maniskill.perception.rgbd.features import N_FEATURES as N_APPEARANCE
from nesy_maniskill.perception.rgbd.translator import RGBDConfig, RGBDTranslator
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.tasks.objects import CATALOGUE

MODELS: tuple[str, ...] = tuple(s.model_id for s in CATALOGUE)
N_GEOMETRY = 13  # geometry (10) and stds (3), the first columns
N_OBJECT = N_GEOMETRY + N_APPEARANCE + 2 + len(MODELS) + 3
N_PAIR = 8
# columns of the geometry block
CX, CY, BOTTOM, TOP, HEIGHT, LONG, SHORT = range(7)


@dataclass(frozen=True, eq=False)
class ObjectFeatures:
    """One frame's objects as the baselines see them (N = len(frame.object_names))."""

    features: np.ndarray  # (N, N_OBJECT) float32, zero rows for unseen objects
    seen: np.ndarray  # (N,) bool
    estimates: tuple  # per object: (centre, size, yaw, visibility, covariance), or None when unseen


DETECTOR = RGBDConfig(fit=False)
"""The detector the baselines read: ``rgbd`` with its measured boxes, not the model fit,
as the shipped checkpoints were trained on (a fitted detector changes their inputs)."""


def object_features(frame: SensorFrame, detector: RGBDTranslator) -> ObjectFeatures:
    """The features of every object of ``frame`` (see the module docstring)."""
    obs, q, boxes, extras = detector.evidence(frame)  # bottom/top: above the table
    n = len(frame.object_names)
    out = np.zeros((n, N_OBJECT), dtype=np.float32)
    seen = np.zeros(n, dtype=bool)
    estimates: list = [None] * n
    mass = q.sum(axis=0) if q.shape[0] else np.zeros(n)
    for j, spec in enumerate(frame.catalogue):
        if boxes is None or mass[j] < detector.config.seen_mass:
            continue
        s = int(np.argmax(q[:, j]))
        centre, _, _, vis, _ = extras[s]
        yaw = float(boxes.yaw[s])
        bottom, top = float(boxes.bottom[s]), float(boxes.top[s])
        geometry = [centre[0], centre[1], bottom, top, top - bottom, *boxes.extents[s],
                    np.cos(2 * yaw), np.sin(2 * yaw), vis,
                    boxes.sigma_xy[s], boxes.sigma_top[s], boxes.sigma_bottom[s]]
        one_hot = np.zeros(len(MODELS))
        one_hot[MODELS.index(spec.model_id)] = 1.0
        out[j] = np.concatenate([geometry, obs.features[s], [q[s, j], mass[j]], one_hot, spec.size])
        seen[j] = True
        estimates[j] = extras[s]
    return ObjectFeatures(out, seen, tuple(estimates))


def pair_geometry(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., N_PAIR) relative geometry of objects ``a`` over ``b`` (raw feature rows
    (..., N_OBJECT)): dx, dy, the centre distance, ``bottom_a - top_b`` (a resting on b:
    ~0), ``bottom_b - top_a``, the footprint gaps along x and y (negative: the boxes'
    footprints overlap on that axis, taking the long side as a bound), and the height
    difference. Computed inside the models, so training and run time agree."""
    dx, dy = a[..., CX] - b[..., CX], a[..., CY] - b[..., CY]
    reach = (a[..., LONG] + b[..., LONG]) / 2
    return torch.stack([
        dx, dy, torch.sqrt(dx**2 + dy**2 + 1e-12),
        a[..., BOTTOM] - b[..., TOP], b[..., BOTTOM] - a[..., TOP],
        dx.abs() - reach, dy.abs() - reach, a[..., HEIGHT] - b[..., HEIGHT],
    ], dim=-1)
