"""``ns-vqa``: the NS-VQA pipeline (Yi, Wu, Gan, Torralba, Kohli & Tenenbaum, 2018,
"Neural-Symbolic VQA: Disentangling Reasoning from Vision and Language Understanding",
NeurIPS) on the sensor-only learned network.

NS-VQA parses the scene into a structural representation with a detector and an
attribute network, then runs a deterministic symbolic executor on it. Here:

* **detector**: ``learned-rgbd``'s object queries (boxes and objectness);
* **attribute network**: its identity head names them, one-to-one over the episode's
  models (Hungarian on objectness x identity,
  :func:`~nesy_maniskill.perception.learned.sensor_model.assign_queries`): the episode's
  object list is known, so each object gets the query that best fits it, with no
  confidence cut (a plain 0.5 cut on the objectness would leave most objects unseen: the
  network's objectness of real objects is mostly 0.2-0.7, measured on 8 noisy scenes);
  its relation GNN gives the relations of the named objects with depth in their boxes;
* **executor**: every attribute and relation thresholded at a plain 0.5 into one
  symbolic state, planned on by the deterministic ``ns-vqa`` policy.

What ``learned-rgbd`` adds on top and this pipeline leaves out: the Platt-calibrated
naming confidence and its acceptance threshold, mixing doubtful names towards the
relations' priors, the relation temperatures and the On geometry check (and the MRF and
information gathering further down the loop). Objects no accepted query names are
unseen (0.5, no estimate); ``deterministic=False`` reports the network's raw
probabilities instead of the thresholded state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from nesy_maniskill.perception.baselines.translator import threshold_belief
from nesy_maniskill.perception.learned.model import put_pair_probs
from nesy_maniskill.perception.learned.sensor_model import (
    assign_queries,
    catalogue_indices,
    relate_queries,
)
from nesy_maniskill.perception.learned.sensor_translator import (
    Detections,
    LearnedRGBDConfig,
    LearnedRGBDTranslator,
)
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import (
    ProbabilisticSymbolicState,
    Relation,
    uninformative_probs,
)


@dataclass(frozen=True)
class NSVQAConfig:
    """``checkpoint``: a ``train-rgbd`` file (empty: the shipped ``learned_rgbd.pt``);
    ``deterministic``: threshold at 0.5 (the executor's state)."""

    checkpoint: str = ""
    device: str = "cpu"
    deterministic: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.deterministic, bool):
            raise ValueError(f"deterministic must be True or False, got {self.deterministic!r}")
        LearnedRGBDConfig(checkpoint=self.checkpoint, device=self.device)  # checks the device


@register_translator("ns-vqa", config=NSVQAConfig,
                     description="NS-VQA pipeline: learned-rgbd's detector and attribute network, plain 0.5 thresholds (baseline)")
class NSVQATranslator(LearnedRGBDTranslator):
    """Detector + attribute network + thresholded state (module docstring)."""

    privileged = False

    def __init__(self, config: NSVQAConfig = NSVQAConfig()) -> None:
        super().__init__(LearnedRGBDConfig(checkpoint=config.checkpoint, device=config.device,
                                           calibrate=False, validate_on=False))
        self.nsvqa = config
        self.thresholded = config.deterministic

    def translate(self, frame: SensorFrame) -> ProbabilisticSymbolicState:
        if not isinstance(frame, SensorFrame):
            raise TypeError(f"ns-vqa is sensor-only and takes a SensorFrame, got {type(frame).__name__}")
        return self.parse(frame, self.detect(frame))

    @torch.no_grad()
    def parse(self, frame: SensorFrame, det: Detections) -> ProbabilisticSymbolicState:
        """The scene's structural representation from the network's detections."""
        names = frame.object_names
        n = len(names)
        probs = uninformative_probs(n)
        assignment = assign_queries(det.objectness, det.id_prob,
                                    catalogue_indices([s.model_id for s in frame.catalogue]))
        chosen = np.maximum(assignment.query, 0)
        points, counts = det.stats.points[chosen], det.stats.counts[chosen]
        seen = (assignment.query >= 0) & np.isfinite(points).all(1)
        idx = np.flatnonzero(seen)
        if len(idx):
            slots = torch.as_tensor(assignment.query[idx], device=self.device)[None]
            pair, clear, _ = relate_queries(
                self.model, det.slot_feats, det.boxes, det.stats.points[None], slots,
                torch.ones(1, len(idx), dtype=torch.bool, device=self.device),
            )
            put_pair_probs(probs, idx, torch.sigmoid(pair[0]).double().cpu().numpy())
            probs[Relation.CLEAR][idx] = torch.sigmoid(clear[0]).double().cpu().numpy()
        if self.nsvqa.deterministic:
            probs = threshold_belief(probs, seen)
        estimates = {names[k]: self._estimate(frame, names[k], points[k], int(counts[k])) for k in idx}
        return ProbabilisticSymbolicState(names, probs, estimates)
