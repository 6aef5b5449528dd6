"""The learned translator (``make_translator("learned", checkpoint=PATH)``).

A trained :class:`~nesy_maniskill.perception.learned.model.RelationNet` reads the RGB
image; its query slots are matched to the frame's segmented objects, so the relation
probabilities come out indexed by object name. Then, with the settings saved in the
checkpoint: temperature scaling (calibration fitted on validation scenes) and the
spatial check of ``On`` against the object estimates
(:func:`~nesy_maniskill.symbolic.thresholds.validate_on`). The per-relation thresholds
fitted on validation are in :attr:`LearnedTranslator.thresholds` for whoever turns the
belief into a deterministic state (e.g. ``SymbolicPerceptionWrapper(thresholds=...)``).

Object estimates (position, size, yaw, visibility) come from depth back-projection of
each object's segment, measured by the geometric translator's
:meth:`~nesy_maniskill.perception.geometric.GeometricTranslator.observe`: the network
decides relations, not metric geometry. Objects with fewer than ``min_pixels``
segmented pixels (or no valid depth) are unseen: 0.5 for every atom about them, no
estimate. The class registers itself as ``learned`` (``nesy_maniskill.perception``
imports this module).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.geometric import GeometricConfig, GeometricTranslator
from nesy_maniskill.perception.learned.checkpoint import Checkpoint, load_checkpoint
from nesy_maniskill.perception.learned.checkpoint_translator import (
    CheckpointConfig,
    CheckpointTranslator,
)
from nesy_maniskill.perception.learned.features import mask_points, segmentation_boxes
from nesy_maniskill.perception.learned.model import forward_matched, put_pair_probs
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    ProbabilisticSymbolicState,
    Relation,
    uninformative_probs,
)
from nesy_maniskill.symbolic.thresholds import Thresholds

DEFAULT_CHECKPOINT = (
    Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "learned_translator.pt"
)
"""The shipped checkpoint (see ``docs/learned_translator.md`` for how it was trained)."""


@dataclass(frozen=True)
class LearnedConfig(CheckpointConfig):
    """Settings of the learned translator: those of every learned translator
    (:class:`~nesy_maniskill.perception.learned.checkpoint_translator.CheckpointConfig`:
    ``checkpoint``, empty for the shipped one, ``device``, ``calibrate``, ``validate_on``)
    and ``min_pixels``: fewer segmented pixels make an object unseen.
    """

    DEFAULT_CHECKPOINT: ClassVar[Path] = DEFAULT_CHECKPOINT

    min_pixels: int = 10

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.min_pixels, bool) or not isinstance(self.min_pixels, int) or self.min_pixels < 1:
            raise ValueError(f"min_pixels must be an integer >= 1, got {self.min_pixels!r}")


@register_translator(
    "learned",
    config=LearnedConfig,
    description="ResNet-18 + object queries + relation GNN, slots matched to simulator segments (privileged)",
)
class LearnedTranslator(CheckpointTranslator):
    """RGB -> matched object slots -> relation GNN -> belief (see module docstring).

    A PRIVILEGED reference (``privileged = True``): its slots are matched to the
    simulator's segments and its 3D points come from them. ``learned-rgbd`` is the
    sensor-only version of the same network.
    """

    reads_simulator = False
    privileged = True
    config_type = LearnedConfig
    train_command = "train"
    load_checkpoint = staticmethod(load_checkpoint)

    def use(self, checkpoint: Checkpoint) -> None:
        super().use(checkpoint)
        self.thresholds: Thresholds = checkpoint.thresholds or Thresholds()
        self.geometric = GeometricTranslator(GeometricConfig(min_pixels=self.config.min_pixels))

    # ------------------------------------------------------------------ translating
    def translate_raw(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        """The network's belief with estimates, before calibration and the On check."""
        names = frame.object_names
        n = len(names)
        probs = uninformative_probs(n)
        ids = np.asarray(frame.seg_ids)
        mp = self.config.min_pixels
        boxes, counts = segmentation_boxes(frame.segmentation, ids, mp)
        points = mask_points(frame.depth, frame.segmentation, ids, frame.intrinsics, frame.cam2world, mp)
        seen = (counts >= mp) & np.isfinite(points).all(axis=1)
        idx = np.flatnonzero(seen)
        if len(idx):
            pair, clear = self._relate(frame.rgb, boxes[idx], points[idx])
            put_pair_probs(probs, idx, pair)
            probs[Relation.CLEAR][idx] = clear
        observed = self.geometric.observe(frame)
        estimates = {
            o.name: ObjectEstimate(o.name, o.centre, o.size, o.yaw, o.visibility)
            for o in observed.values() if seen[names.index(o.name)]
        }
        return ProbabilisticSymbolicState(names, probs, estimates)

    @torch.no_grad()
    def _relate(self, rgb: np.ndarray, boxes: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        image = self.image_tensor(rgb)
        k = len(boxes)
        out = forward_matched(
            self.model,
            image,
            torch.as_tensor(boxes, dtype=torch.float32, device=self.device)[None],
            torch.ones(1, k, dtype=torch.bool, device=self.device),
            torch.as_tensor(points, dtype=torch.float32, device=self.device)[None],
        )
        pair = torch.sigmoid(out.pair_logits[0]).double().cpu().numpy()
        clear = torch.sigmoid(out.clear_logits[0]).double().cpu().numpy()
        return pair, clear
