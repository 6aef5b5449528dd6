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

import cv2
import numpy as np
import torch

from nesy_maniskill.perception.base import PerceptionFrame, Translator
from nesy_maniskill.perception.geometric import GeometricConfig, GeometricTranslator
from nesy_maniskill.perception.learned.checkpoint import Checkpoint, load_checkpoint
from nesy_maniskill.perception.learned.features import mask_points, segmentation_boxes
from nesy_maniskill.perception.learned.model import forward_matched, put_pair_probs
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    ProbabilisticSymbolicState,
    Relation,
    uninformative_probs,
)
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.thresholds import OnGeometry, Thresholds, validate_on

DEFAULT_CHECKPOINT = (
    Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "learned_translator.pt"
)
"""The shipped checkpoint (see ``docs/learned_translator.md`` for how it was trained)."""


@dataclass(frozen=True)
class LearnedConfig:
    """Settings of the learned translator.

    ``checkpoint``: a file written by ``nesy-maniskill train`` (empty: the shipped one);
    ``calibrate`` / ``validate_on``: apply the checkpoint's temperature scaling and the
    On geometry check; ``min_pixels``: fewer segmented pixels make an object unseen.
    """

    checkpoint: str = ""
    device: str = "cpu"
    calibrate: bool = True
    validate_on: bool = True
    min_pixels: int = 10

    def __post_init__(self) -> None:
        if not isinstance(self.checkpoint, str | Path):
            raise ValueError(f"checkpoint must be a path, got {self.checkpoint!r}")
        object.__setattr__(self, "checkpoint", str(self.checkpoint))
        for name in ("calibrate", "validate_on"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if isinstance(self.min_pixels, bool) or not isinstance(self.min_pixels, int) or self.min_pixels < 1:
            raise ValueError(f"min_pixels must be an integer >= 1, got {self.min_pixels!r}")
        try:
            torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ValueError(f"device must be a torch device such as 'cpu' or 'cuda', got {self.device!r}") from None

    @property
    def checkpoint_path(self) -> Path:
        return Path(self.checkpoint) if self.checkpoint else DEFAULT_CHECKPOINT


def postprocess(
    raw: ProbabilisticSymbolicState,
    calibrator: Calibrator | None,
    on_geometry: OnGeometry | None,
) -> ProbabilisticSymbolicState:
    """Calibrate, then veto geometrically impossible On atoms (``None`` skips a step)."""
    belief = raw if calibrator is None else calibrator.apply(raw)
    return belief if on_geometry is None else validate_on(belief, on_geometry)


@register_translator(
    "learned",
    config=LearnedConfig,
    description="ResNet-18 + object queries + relation GNN, slots matched to simulator segments (privileged)",
)
class LearnedTranslator(Translator):
    """RGB -> matched object slots -> relation GNN -> belief (see module docstring).

    A PRIVILEGED reference (``privileged = True``): its slots are matched to the
    simulator's segments and its 3D points come from them. ``learned-rgbd`` is the
    sensor-only version of the same network.
    """

    reads_simulator = False
    privileged = True

    def __init__(self, config: LearnedConfig = LearnedConfig()) -> None:
        self.config = config
        path = config.checkpoint_path
        if not path.is_file():
            where = "the shipped checkpoint" if not config.checkpoint else "checkpoint"
            raise FileNotFoundError(
                f"{where} {path} does not exist; train one with `nesy-maniskill train` "
                "and pass checkpoint=PATH"
            )
        self._use(load_checkpoint(path, config.device))

    @classmethod
    def from_checkpoint(cls, checkpoint: Checkpoint, config: LearnedConfig = LearnedConfig()) -> LearnedTranslator:
        """A translator around an in-memory checkpoint (how training evaluates itself)."""
        self = cls.__new__(cls)
        self.config = config
        self._use(checkpoint)
        return self

    def _use(self, checkpoint: Checkpoint) -> None:
        self.checkpoint = checkpoint
        self.model = checkpoint.model.eval()
        self.device = next(self.model.parameters()).device
        self.thresholds: Thresholds = checkpoint.thresholds or Thresholds()
        self.calibrator = checkpoint.calibrator if self.config.calibrate else None
        self.on_geometry = checkpoint.on_geometry if self.config.validate_on else None
        self.geometric = GeometricTranslator(GeometricConfig(min_pixels=self.config.min_pixels))

    # ------------------------------------------------------------------ translating
    def translate(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        return postprocess(self.translate_raw(frame), self.calibrator, self.on_geometry)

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
        size = self.checkpoint.image_size
        if rgb.shape[:2] != (size, size):
            rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
        image = torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1)))[None].to(self.device)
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
