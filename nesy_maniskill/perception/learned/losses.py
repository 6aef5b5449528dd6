"""The multi-task loss ``L = L_det + rel_weight * L_rel`` of the learned translator.

* ``L_det``: smooth-L1 between each object's segmentation box and the box of the query
  slot matched to it, averaged over objects, plus binary cross-entropy of every slot's
  objectness (1 for matched slots, 0 for the rest), averaged over slots.
* ``L_rel``: focal loss ``-alpha (1 - p_t)^gamma log p_t`` of every relation atom over
  the seen objects. ``alpha`` is a plain scale here: with the class-balancing form
  (``alpha`` for positives, ``1 - alpha`` for negatives) the paper's ``alpha = 1``
  would give negatives no weight at all. Atoms are weighted per relation (``On`` x 2:
  it is rare and the one the tasks are about) and per scene (3-4-object scenes x 2), and
  the weighted sum is divided by the number of atoms, so weights raise an atom's share
  of the loss rather than being normalised away.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from nesy_maniskill.perception.learned.config import LossConfig
from nesy_maniskill.perception.learned.model import PAIR_RELATIONS
from nesy_maniskill.symbolic.atoms import Relation


def focal_loss(
    logits: torch.Tensor, targets: torch.Tensor, gamma: float = 2.0, alpha: float = 1.0
) -> torch.Tensor:
    """Element-wise ``-alpha (1 - p_t)^gamma log p_t`` with ``p_t`` the probability of the
    target class (computed from logits, stable for large ``|logit|``)."""
    targets = targets.to(logits.dtype)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")  # -log p_t
    p = torch.sigmoid(logits)
    p_t = p * targets + (1 - p) * (1 - targets)
    return alpha * (1 - p_t) ** gamma * ce


@dataclass(frozen=True)
class Targets:
    """What one batch is scored against (M = padded object count, N = query slots).

    ``boxes`` (B, M, 4) segmentation boxes; ``valid`` (B, M) seen objects; ``pairs``
    (B, M, M, 4) labels in :data:`PAIR_RELATIONS` order; ``clear`` (B, M);
    ``num_objects`` (B,) objects in the scene (seen or not).
    """

    boxes: torch.Tensor
    valid: torch.Tensor
    pairs: torch.Tensor
    clear: torch.Tensor
    num_objects: torch.Tensor


def detection_loss(
    pred_boxes: torch.Tensor,
    objectness: torch.Tensor,
    slots: torch.Tensor,
    targets: Targets,
) -> torch.Tensor:
    """Smooth-L1 on matched boxes + BCE objectness; ``slots`` (B, M) from the matching."""
    valid = targets.valid
    matched = torch.take_along_dim(pred_boxes, slots[..., None].expand(-1, -1, 4), dim=1)
    l1 = F.smooth_l1_loss(matched, targets.boxes, reduction="none", beta=0.05).sum(-1)
    box = (l1 * valid).sum() / valid.sum().clamp(min=1)
    hits = F.one_hot(slots, objectness.shape[1]) * valid[..., None]  # (B, M, N)
    obj_target = hits.amax(dim=1).to(objectness.dtype)
    obj = F.binary_cross_entropy_with_logits(objectness, obj_target)
    return box + obj


def relation_loss(
    pair_logits: torch.Tensor,
    clear_logits: torch.Tensor,
    targets: Targets,
    config: LossConfig = LossConfig(),
) -> torch.Tensor:
    """Weighted focal loss over the atoms of the seen objects (see module docstring)."""
    valid = targets.valid
    m = valid.shape[1]
    eye = torch.eye(m, dtype=torch.bool, device=valid.device)
    pair_mask = (valid[:, :, None] & valid[:, None, :] & ~eye).to(pair_logits.dtype)
    small = (targets.num_objects <= config.small_scene_max_objects).to(pair_logits.dtype)
    scene_w = 1.0 + (config.small_scene_weight - 1.0) * small
    rel_w = torch.tensor(
        [config.on_weight if r is Relation.ON else 1.0 for r in PAIR_RELATIONS],
        dtype=pair_logits.dtype, device=pair_logits.device,
    )
    fl_pairs = focal_loss(pair_logits, targets.pairs, config.gamma, config.alpha)
    fl_clear = focal_loss(clear_logits, targets.clear, config.gamma, config.alpha)
    w_pairs = pair_mask[..., None] * rel_w * scene_w[:, None, None, None]
    w_clear = valid.to(clear_logits.dtype) * scene_w[:, None]
    total = (fl_pairs * w_pairs).sum() + (fl_clear * w_clear).sum()
    count = pair_mask.sum() * len(PAIR_RELATIONS) + valid.sum()
    return total / count.clamp(min=1)


def total_loss(
    det: torch.Tensor, rel: torch.Tensor, config: LossConfig = LossConfig()
) -> torch.Tensor:
    return det + config.rel_weight * rel
