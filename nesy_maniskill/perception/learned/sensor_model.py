"""``learned-rgbd``'s network: the ``learned`` RelationNet whose queries also name the object.

The privileged ``learned`` translator matches its query slots to the simulator's segments
to know which slot is which object. Here each query predicts, besides its box and
objectness, the catalogue identity of what it sees (logits over the
:data:`~nesy_maniskill.tasks.objects.CATALOGUE`'s models, a small head beside the
detection head, as DETR's class head (Carion et al., ECCV 2020)). Its input is the
query's slot feature and the descriptors of the foreground inside its box (mean and
spread of colour, height above the table, horizontal extent:
:func:`.sensor_features.box_stats`), the cues the catalogue describes objects by. The graph network's 3D
edge input is the median foreground depth point inside each query's *predicted* box
(:mod:`.sensor_features`), so nothing at inference comes from the simulator.

* **training** (:func:`forward_train`): DETR's bipartite matching of queries to the
  ground-truth objects (segments are allowed when making training targets), cost
  ``1 - IoU + L1 - p(true model)``; the matched queries get box, objectness and identity
  targets, and the graph network runs over them in object order;
* **inference** (:func:`assign_queries`): the identity probabilities restricted to the
  episode's models (``SensorFrame.catalogue``), times objectness, give each query-object
  pair a score; a one-to-one Hungarian assignment on ``-log score`` names the queries.

The backbone, decoder, detection head and graph network are the shipped ``learned``
checkpoint's (:func:`init_from_learned`), fine-tuned; only the identity head (33 k
parameters, 67 kB in fp16) is new, so the checkpoint stays under 25 MB.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import nn

from nesy_maniskill.learning.resnet import FEATURE_DIM
from nesy_maniskill.perception.learned.config import ModelConfig
from nesy_maniskill.perception.learned.features import box_iou, edge_features
from nesy_maniskill.perception.learned.model import (
    RelationNet,
    _mlp,
    gather_slots,
)
from nesy_maniskill.perception.learned.sensor_features import (
    NUM_DESCRIPTORS,
    ForegroundGrid,
    box_stats,
)
from nesy_maniskill.tasks.objects import CATALOGUE

MODEL_IDS: tuple[str, ...] = tuple(s.model_id for s in CATALOGUE)
"""The identity head's classes, in catalogue order."""
IDENTITY_HIDDEN = 64
ID_MATCH_WEIGHT = 1.0
"""Weight of ``-p(true model)`` in the training matching cost (DETR uses 1 too)."""
_EPS = 1e-6


class SensorRelationNet(nn.Module):
    """RelationNet + an identity head on every query slot (see module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.net = RelationNet(config)
        self.identity_head = _mlp(FEATURE_DIM + NUM_DESCRIPTORS, IDENTITY_HIDDEN, len(MODEL_IDS))

    def features(self, images: torch.Tensor) -> torch.Tensor:
        """The backbone's feature map (B, 512, h, w) of ``images`` (B, 3, H, W), uint8 or [0, 1]."""
        if images.dtype == torch.uint8:
            images = images.float() / 255.0
        return self.net.backbone((images - self.net.mean) / self.net.std)

    def detect_features(self, fmap: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """slots (B, N, 512), boxes (B, N, 4), objectness logits (B, N) from a feature map
        (training with a frozen backbone caches it)."""
        slots = self.net.decoder(fmap)
        out = self.net.det_head(slots)
        return slots, torch.sigmoid(out[..., :4]), out[..., 4]

    def identify(self, slots: torch.Tensor, descriptors: torch.Tensor) -> torch.Tensor:
        """Identity logits (B, N, 11) from the slot features and the box descriptors."""
        return self.identity_head(torch.cat([slots, descriptors.to(slots.dtype)], -1))

    def relate(self, slots: torch.Tensor, edges: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.net.relate(slots, edges, valid)


def init_from_learned(model: SensorRelationNet, learned: RelationNet) -> None:
    """Copy the privileged ``learned`` network's trained weights into ``model.net``."""
    model.net.load_state_dict(learned.state_dict())


def match_cost_identity(pred_boxes: np.ndarray, id_prob: np.ndarray, target_boxes: np.ndarray,
                        target_ids: np.ndarray) -> np.ndarray:
    """(Q, T) training matching cost: ``1 - IoU + L1 - ID_MATCH_WEIGHT * p(true model)``."""
    p = torch.as_tensor(pred_boxes, dtype=torch.float32)[:, None]
    t = torch.as_tensor(target_boxes, dtype=torch.float32)[None]
    iou = box_iou(p, t).numpy()
    l1 = np.abs(pred_boxes[:, None, :] - target_boxes[None, :, :]).sum(-1)
    return (1.0 - iou) + l1 - ID_MATCH_WEIGHT * id_prob[:, target_ids]


def match_training(boxes: torch.Tensor, id_logits: torch.Tensor, target_boxes: torch.Tensor,
                   target_ids: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(B, M) query matched to every valid ground-truth object (0 for padding)."""
    pb = boxes.detach().float().cpu().numpy()
    pi = torch.softmax(id_logits.detach().float(), -1).cpu().numpy()
    tb = target_boxes.cpu().numpy()
    ti = target_ids.cpu().numpy()
    ok = valid.cpu().numpy()
    out = np.zeros(ok.shape, dtype=np.int64)
    for b in range(len(ok)):
        idx = np.flatnonzero(ok[b])
        if len(idx):
            rows, cols = linear_sum_assignment(match_cost_identity(pb[b], pi[b], tb[b, idx], ti[b, idx]))
            out[b, idx[cols]] = rows
    return torch.from_numpy(out).to(boxes.device)


@dataclass(frozen=True, eq=False)
class TrainOutput:
    """One training forward pass (N queries, M objects): ``slots`` (B, M) matched query per
    object; ``rel_valid`` (B, M) objects whose matched box holds a 3D point."""

    boxes: torch.Tensor
    objectness: torch.Tensor
    id_logits: torch.Tensor
    slots: torch.Tensor
    rel_valid: torch.Tensor
    pair_logits: torch.Tensor
    clear_logits: torch.Tensor


def query_stats(boxes: torch.Tensor, grids: Sequence[ForegroundGrid]) -> tuple[np.ndarray, torch.Tensor]:
    """Box-depth points (B, N, 3) (NaN: none) and descriptors (B, N, D) of every query's
    predicted box (detached) on its frame's foreground grid."""
    b = boxes.detach().double().cpu().numpy()
    stats = [box_stats(g, bb) for g, bb in zip(grids, b, strict=True)]
    points = np.stack([st.points for st in stats])
    desc = torch.from_numpy(np.stack([st.descriptors for st in stats])).to(boxes.device, torch.float32)
    return points, desc


def relate_queries(model: SensorRelationNet, slot_feats: torch.Tensor, boxes: torch.Tensor,
                   points: np.ndarray, slots: torch.Tensor, valid: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The graph network over queries ``slots`` (B, M): edge features from their predicted
    boxes (detached) and box-depth ``points`` (B, N, 3), in training and at inference
    alike. Returns ``(pair_logits, clear_logits, valid & has a 3D point)``."""
    chosen = np.take_along_axis(points, slots.cpu().numpy()[..., None], axis=1)
    has = torch.from_numpy(np.isfinite(chosen).all(-1)).to(valid.device) & valid
    pts = torch.from_numpy(np.nan_to_num(chosen, nan=0.0)).to(boxes.device, torch.float32)
    edges = edge_features(gather_slots(boxes.detach(), slots), pts)
    pair, clear = model.relate(gather_slots(slot_feats, slots), edges, has)
    return pair, clear, has


def forward_train(model: SensorRelationNet, fmap: torch.Tensor, target_boxes: torch.Tensor,
                  target_ids: torch.Tensor, valid: torch.Tensor, grids: Sequence[ForegroundGrid]) -> TrainOutput:
    """From the backbone's feature map: detect, describe and name every query, match the
    queries to the true objects (boxes and identities), relate the matched ones.

    The identity head reads the slot features detached: naming is learned on top of the
    decoder, so the identity loss cannot move the boxes the depth points come from."""
    feats, boxes, objectness = model.detect_features(fmap)
    points, desc = query_stats(boxes, grids)
    id_logits = model.identify(feats.detach(), desc)
    slots = match_training(boxes, id_logits, target_boxes, target_ids, valid)
    pair, clear, has = relate_queries(model, feats, boxes, points, slots, valid)
    return TrainOutput(boxes, objectness, id_logits, slots, has, pair, clear)


def identity_loss(id_logits: torch.Tensor, slots: torch.Tensor, target_ids: torch.Tensor,
                  valid: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the matched queries' identity logits, averaged over objects."""
    logits = gather_slots(id_logits, slots)
    ce = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), target_ids.reshape(-1), reduction="none")
    w = valid.reshape(-1).to(ce.dtype)
    return (ce * w).sum() / w.sum().clamp(min=1)


@dataclass(frozen=True)
class Assignment:
    """Which query names each episode object: ``query`` (M,) (-1: none) and ``score`` (M,),
    ``objectness * p(model | query, episode)`` of the chosen pair (0 when none)."""

    query: np.ndarray
    score: np.ndarray


def assign_queries(objectness: np.ndarray, id_prob: np.ndarray, episode_models: np.ndarray) -> Assignment:
    """One-to-one assignment of queries to the episode's objects (see module docstring).

    ``objectness`` (Q,) probabilities, ``id_prob`` (Q, 11) over the catalogue,
    ``episode_models`` (M,) catalogue indices of the episode's objects in name order.
    The identity probabilities are renormalised over the episode's models: the robot is
    told which objects it may meet, so the others cannot be there.
    """
    p = id_prob[:, episode_models]
    p = p / np.clip(p.sum(1, keepdims=True), _EPS, None)
    score = objectness[:, None] * p
    m = len(episode_models)
    query = np.full(m, -1, dtype=np.int64)
    best = np.zeros(m)
    if m == 0 or len(objectness) == 0:
        return Assignment(query, best)
    rows, cols = linear_sum_assignment(-np.log(np.clip(score, _EPS, None)))
    query[cols] = rows
    best[cols] = score[rows, cols]
    return Assignment(query, best)


def catalogue_indices(model_ids) -> np.ndarray:
    """Catalogue index of each model id, with a clear error for one not in the catalogue."""
    unknown = [m for m in model_ids if m not in MODEL_IDS]
    if unknown:
        raise ValueError(f"model ids {unknown} are not in the catalogue; valid: {list(MODEL_IDS)}")
    return np.array([MODEL_IDS.index(m) for m in model_ids], dtype=np.int64)
