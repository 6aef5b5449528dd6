"""After training: fit calibration and thresholds on validation, score on test.

Scenes are translated exactly as on the robot: the dataset's frame, with the sensor
noise :class:`~nesy_maniskill.perception.wrapper.SymbolicPerceptionWrapper` adds by
default (seeded), through :class:`~nesy_maniskill.perception.learned.translator.LearnedTranslator`.
The order of the fits follows the translator's pipeline: the temperature is fitted on
the network's raw probabilities; the thresholds on what the translator finally outputs
(calibrated, then On-checked against the estimates), because that is what they will
be applied to. Scores count every atom over every object of the scene, unseen objects
included (their 0.5 counts as "false" at any threshold >= 0.5), so they compare
directly with other translators'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from nesy_maniskill.perception.learned.checkpoint_translator import postprocess
from nesy_maniskill.perception.learned.features import box_iou
from nesy_maniskill.perception.learned.model import RelationNet, forward_matched
from nesy_maniskill.perception.learned.reading import SceneDataset, TrainArrays
from nesy_maniskill.perception.learned.translator import LearnedTranslator
from nesy_maniskill.perception.noise import SensorNoise
from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, SymbolicState
from nesy_maniskill.symbolic.calibration import Calibrator, ece, fit_calibrator
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.thresholds import Thresholds, fit_thresholds, relation_scores

WRAPPER_NOISE = SensorNoise(rgb_std=2.0, depth_std=0.002, depth_dropout=0.01)
"""The wrapper's default sensor noise, applied to every evaluated frame."""


def translate_scenes(
    translator: LearnedTranslator,
    dataset: SceneDataset,
    indices: Sequence[int],
    seed: int = 0,
    progress: bool = False,
    desc: str = "translate",
) -> tuple[list[ProbabilisticSymbolicState], list[SymbolicState]]:
    """Raw beliefs (before calibration and the On check) and true states of ``indices``."""
    beliefs, truths = [], []
    for i in tqdm(indices, desc=desc, disable=not progress, unit="scene"):
        frame, truth = dataset.scene(i)
        frame = WRAPPER_NOISE.apply(frame, derive_rng(seed, i))
        beliefs.append(translator.translate_raw(frame))
        truths.append(truth)
    return beliefs, truths


@dataclass(frozen=True)
class PosthocFit:
    calibrator: Calibrator
    thresholds: Thresholds


def fit_posthoc(
    translator: LearnedTranslator,
    raw: Sequence[ProbabilisticSymbolicState],
    truths: Sequence[SymbolicState],
) -> PosthocFit:
    """Per-relation temperatures on ``raw``, then F1-optimal thresholds on the output."""
    calibrator = fit_calibrator(raw, truths, method="temperature")
    final = [postprocess(b, calibrator, translator.checkpoint.on_geometry) for b in raw]
    return PosthocFit(calibrator, fit_thresholds(final, truths))


def score(
    beliefs: Sequence[ProbabilisticSymbolicState],
    truths: Sequence[SymbolicState],
    thresholds: Thresholds,
    raw: Sequence[ProbabilisticSymbolicState] | None = None,
) -> dict[str, Any]:
    """Per relation: threshold, precision, recall, F1, ECE (and raw ECE); macro F1."""
    scores = relation_scores(beliefs, truths, thresholds)
    pairs = paired_arrays(beliefs, truths)
    raw_pairs = paired_arrays(raw, truths) if raw is not None else None
    out: dict[str, Any] = {"scenes": len(beliefs), "relations": {}}
    for rel, s in scores.items():
        p, y = pairs[rel]
        entry = {
            "threshold": s.threshold, "precision": s.precision, "recall": s.recall, "f1": s.f1,
            "positives": int(y.sum()), "atoms": int(y.size), "ece": ece(p, y),
        }
        if raw_pairs is not None:
            entry["ece_raw"] = ece(*raw_pairs[rel])
        out["relations"][rel.value] = entry
    out["macro_f1"] = float(np.mean([s.f1 for s in scores.values()]))
    return out


@torch.no_grad()
def detection_quality(model: RelationNet, arrays: TrainArrays, batch_size: int = 32) -> dict[str, float]:
    """How well the image part finds objects on its own (the relations do not need it to).

    ``mean_iou``: IoU of each seen object's segmentation box with its matched slot's
    box; ``iou_50``: the share of them above 0.5; ``objectness_accuracy``: the share
    of slots whose objectness (> 0.5) says correctly whether an object was matched.
    """
    model.eval()
    device = next(model.parameters()).device
    ious, correct, slots_total = [], 0, 0
    for start in range(0, len(arrays), batch_size):
        rows = np.arange(start, min(start + batch_size, len(arrays)))
        valid = torch.from_numpy(arrays.valid[rows]).to(device)
        target = torch.from_numpy(arrays.boxes[rows]).to(device)
        out = forward_matched(
            model, torch.from_numpy(arrays.images[rows]).to(device), target, valid,
            torch.from_numpy(arrays.points[rows]).to(device),
        )
        matched = torch.take_along_dim(out.boxes, out.slots[..., None].expand(-1, -1, 4), dim=1)
        ious.append(box_iou(matched, target)[valid].cpu().numpy())
        hit = torch.nn.functional.one_hot(out.slots, out.boxes.shape[1]) * valid[..., None]
        is_obj = hit.amax(dim=1).bool()
        correct += int(((out.objectness > 0) == is_obj).sum())
        slots_total += is_obj.numel()
    iou = np.concatenate(ious) if ious else np.zeros(0)
    return {
        "objects": int(iou.size),
        "mean_iou": float(iou.mean()) if iou.size else float("nan"),
        "iou_50": float((iou > 0.5).mean()) if iou.size else float("nan"),
        "objectness_accuracy": correct / max(slots_total, 1),
    }
