"""``learned-rgbd``: the learned translator made sensor-only (``privileged = False``).

It reads a :class:`~nesy_maniskill.perception.sensing.SensorFrame` (colour, depth,
calibration, the arm's own posed surface, the episode's catalogue) and nothing else:

1. the network (:mod:`.sensor_model`) gives every query a box, an objectness and
   identity probabilities over the catalogue's models;
2. the depth image becomes a grid of world points with the table and the arm removed
   (:mod:`.sensor_features`);
3. queries are assigned one-to-one to the episode's objects (Hungarian on ``-log``
   objectness x identity restricted to the episode's models); the assignment score is
   calibrated (Platt, fitted on validation) into ``q``, the probability that the query
   really is that object; objects with ``q`` below ``min_confidence`` or no foreground
   depth in their box are unseen (0.5, no estimate);
4. the relation GNN runs over the accepted queries, in object order, on their predicted
   boxes and box-depth points;
5. identity uncertainty is carried into the relations: a wrong identity makes the
   network's answer about some other object, which says nothing about this one, whose
   atom is then only as likely as the relation is in general (its training-data rate
   ``pi``), so ``P = q_a q_b P_net + (1 - q_a q_b) pi`` (``Clear``: ``q P_net + (1 - q)
   pi``), the law of total probability over "both named right" or not; then the relation
   temperatures and the On geometry check, as ``learned`` does. (Mixing towards 0.5
   instead would make a rare relation such as On look 25x likelier than it is.)

Estimates: the median foreground point in the box (the visible surface's centre) with the
catalogue's size of the identified model (yaw unknown: 0) and a visibility from the point
count against the model's expected visible area.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from nesy_maniskill.perception.learned.checkpoint_translator import (
    CheckpointConfig,
    CheckpointTranslator,
)
from nesy_maniskill.perception.learned.model import PAIR_RELATIONS, put_pair_probs
from nesy_maniskill.perception.learned.sensor_checkpoint import (
    IdentityCalibration,
    SensorCheckpoint,
    load_sensor_checkpoint,
)
from nesy_maniskill.perception.learned.sensor_features import (
    GRID,
    BoxStats,
    ForegroundGrid,
    box_stats,
    foreground_grid,
)
from nesy_maniskill.perception.learned.sensor_model import (
    assign_queries,
    catalogue_indices,
    relate_queries,
)
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    ProbabilisticSymbolicState,
    Relation,
    uninformative_probs,
)

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "learned_rgbd.pt"
"""The shipped checkpoint (``docs/learned_translator.md``, section ``learned-rgbd``)."""


@dataclass(frozen=True)
class LearnedRGBDConfig(CheckpointConfig):
    """The settings of every learned translator
    (:class:`~nesy_maniskill.perception.learned.checkpoint_translator.CheckpointConfig`;
    ``checkpoint``: a ``train-rgbd`` file, empty for the shipped one) and
    ``min_confidence``: the calibrated identity confidence below which an object is unseen
    (negative: the checkpoint's)."""

    DEFAULT_CHECKPOINT: ClassVar[Path] = DEFAULT_CHECKPOINT

    min_confidence: float = -1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.min_confidence <= 1.0:
            raise ValueError(f"min_confidence must be <= 1 (negative: the checkpoint's), got {self.min_confidence}")


@dataclass(frozen=True, eq=False)
class Detections:
    """The network's part of one frame: per query (Q) box, objectness and identity
    probabilities, the slot features, the frame's foreground grid and the boxes' stats."""

    boxes: torch.Tensor  # (1, Q, 4)
    objectness: np.ndarray  # (Q,)
    id_prob: np.ndarray  # (Q, 11)
    slot_feats: torch.Tensor  # (1, Q, 512)
    grid: ForegroundGrid
    stats: BoxStats


@dataclass(frozen=True, eq=False)
class Perception:
    """What ``learned-rgbd`` made of one frame, per object (M): the query it was given
    (-1: none), the raw assignment score, the calibrated confidence ``q``, the box-depth
    point (NaN: none) and whether it was accepted; ``belief`` before the temperatures."""

    belief: ProbabilisticSymbolicState
    query: np.ndarray
    score: np.ndarray
    confidence: np.ndarray
    points: np.ndarray
    accepted: np.ndarray


def platt(score: np.ndarray, identity: IdentityCalibration) -> np.ndarray:
    """Calibrated identity confidence of raw assignment scores (see IdentityCalibration)."""
    s = np.clip(np.asarray(score, dtype=np.float64), 1e-6, 1 - 1e-6)
    return 1.0 / (1.0 + np.exp(-(identity.a * np.log(s / (1 - s)) + identity.b)))


@register_translator(
    "learned-rgbd",
    config=LearnedRGBDConfig,
    description="sensor-only learned translator: queries predict boxes and catalogue identities, box-depth GNN",
)
class LearnedRGBDTranslator(CheckpointTranslator):
    """SensorFrame -> detect and name objects -> relation GNN -> belief (module docstring)."""

    privileged = False

    config_type = LearnedRGBDConfig
    train_command = "train-rgbd"
    load_checkpoint = staticmethod(load_sensor_checkpoint)

    def use(self, checkpoint: SensorCheckpoint) -> None:
        super().use(checkpoint)
        self.thresholds = checkpoint.thresholds
        identity = checkpoint.identity
        if self.config.min_confidence >= 0:
            identity = dataclasses.replace(identity, min_confidence=self.config.min_confidence)
        self.identity = identity

    # ------------------------------------------------------------------ translating
    def translate(self, frame: SensorFrame) -> ProbabilisticSymbolicState:
        if not isinstance(frame, SensorFrame):
            raise TypeError(f"learned-rgbd is sensor-only and takes a SensorFrame, got {type(frame).__name__}")
        return super().translate(frame)

    def translate_raw(self, frame: SensorFrame) -> ProbabilisticSymbolicState:
        """The belief before the relation temperatures and the On check."""
        return self.interpret(frame, self.detect(frame)).belief

    @torch.no_grad()
    def detect(self, frame: SensorFrame) -> Detections:
        """Run the image part and build the foreground grid."""
        image = self.image_tensor(frame.rgb)
        feats, boxes, objectness = self.model.detect_features(self.model.features(image))
        grid = foreground_grid(frame.rgb, frame.depth, frame.intrinsics, frame.cam2world, frame.robot)
        stats = box_stats(grid, boxes[0].double().cpu().numpy())
        desc = torch.from_numpy(stats.descriptors)[None].to(self.device, torch.float32)
        id_logits = self.model.identify(feats, desc)
        return Detections(
            boxes=boxes,
            objectness=torch.sigmoid(objectness[0]).double().cpu().numpy(),
            id_prob=torch.softmax(id_logits[0].double(), -1).cpu().numpy(),
            slot_feats=feats,
            grid=grid,
            stats=stats,
        )

    @torch.no_grad()
    def interpret(self, frame: SensorFrame, det: Detections) -> Perception:
        """Name the queries, relate the accepted ones, mix in the identity confidence."""
        names = frame.object_names
        n = len(names)
        probs = uninformative_probs(n)
        assignment = assign_queries(det.objectness, det.id_prob,
                                    catalogue_indices([s.model_id for s in frame.catalogue]))
        q = np.where(assignment.query >= 0, platt(assignment.score, self.identity), 0.0)
        chosen = np.maximum(assignment.query, 0)
        points, counts = det.stats.points[chosen], det.stats.counts[chosen]
        accepted = (assignment.query >= 0) & (q >= self.identity.min_confidence) & np.isfinite(points).all(1)
        idx = np.flatnonzero(accepted)
        if len(idx):
            slots = torch.as_tensor(assignment.query[idx], device=self.device)[None]
            pair, clear, _ = relate_queries(
                self.model, det.slot_feats, det.boxes, det.stats.points[None], slots,
                torch.ones(1, len(idx), dtype=torch.bool, device=self.device),
            )
            pair = torch.sigmoid(pair[0]).double().cpu().numpy()
            clear = torch.sigmoid(clear[0]).double().cpu().numpy()
            qa = q[idx]
            qq = (qa[:, None] * qa[None, :])[..., None]
            priors = np.array([self.identity.prior(rel.value) for rel in PAIR_RELATIONS])
            put_pair_probs(probs, idx, qq * pair + (1 - qq) * priors)  # doubtful names: towards the priors
            prior = self.identity.prior(Relation.CLEAR.value)
            probs[Relation.CLEAR][idx] = qa * clear + (1 - qa) * prior
        estimates = {
            names[k]: self._estimate(frame, names[k], points[k], int(counts[k])) for k in idx
        }
        belief = ProbabilisticSymbolicState(names, probs, estimates)
        return Perception(belief, assignment.query, assignment.score, q, points, accepted)

    def _estimate(self, frame: SensorFrame, name: str, point: np.ndarray, count: int) -> ObjectEstimate:
        """Position: the box's median foreground point; size: the identified model's."""
        size = tuple(float(s) for s in frame.spec(name).size)
        cam = frame.world2cam @ np.append(point, 1.0)
        w = frame.shape[1]
        cell = (cam[2] * (w / GRID) / frame.intrinsics[0, 0]) ** 2  # m^2 a grid cell covers there
        expected = size[0] * size[1] + size[2] * max(size[0], size[1])  # top + one side face
        visibility = float(np.clip(count * cell / max(expected, 1e-9), 0.0, 1.0))
        return ObjectEstimate(name, tuple(float(v) for v in point), size, 0.0, visibility)
