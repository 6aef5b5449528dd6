"""Training the LTN and PrediNet baselines on a ``generate-data`` set
(``nesy-maniskill train --model ltn|predinet``).

1. Every scene of the train, val and test splits goes through the ``rgbd`` detector
   (:func:`.data.detector_arrays`): the features the translator will compute at run time.
2. The input standardisation is fitted on the training split's seen objects.
3. Adam on the model's own loss: ``1 - SatAgg`` of the knowledge base for LTN, binary
   cross-entropy for PrediNet; the epoch with the best validation macro F1 (atoms of
   seen objects, truth > 0.5) is kept.
4. Test scores at the 0.5 threshold the translators use, over every atom of every
   object (an unseen object's atoms are 0.5, i.e. predicted false) and over the seen
   ones; for LTN also the axioms' satisfaction. Timings and data sizes go into the
   checkpoint's metadata.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from nesy_maniskill.perception.baselines.checkpoint import MODELS, build_model, save_baseline
from nesy_maniskill.perception.baselines.data import (
    PAIR_RELATIONS,
    Batch,
    DetectorArrays,
    split_arrays,
)
from nesy_maniskill.perception.baselines.features import DETECTOR
from nesy_maniskill.perception.learned.reading import SceneDataset
from nesy_maniskill.perception.rgbd.translator import RGBDTranslator
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.thresholds import precision_recall_f1

AXIOM_CHUNK = 8
"""Scenes per chunk when scoring the LTN axioms' satisfaction (the training batch size)."""


@dataclass(frozen=True)
class BaselineTrainConfig:
    """``model``: ``ltn`` or ``predinet``; ``time_limit_min`` 0 and ``max_train_scenes`` 0: none;
    ``permute_objects``: the slot-order augmentation (for PrediNet, whose queries read the
    flattened slots; LTN's groundings do not depend on the order)."""

    model: str = "ltn"
    epochs: int = 30
    batch_size: int = 8
    lr: float = 1e-3
    seed: int = 0
    time_limit_min: float = 0.0
    max_train_scenes: int = 0
    permute_objects: bool = False  # shuffle each scene's object slots per batch (Batch.permuted)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown baseline model {self.model!r}; valid choices: {sorted(MODELS)}")
        for name in ("epochs", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not self.lr > 0 or self.time_limit_min < 0 or self.max_train_scenes < 0 or self.seed < 0:
            raise ValueError("need lr > 0, time_limit_min >= 0, max_train_scenes >= 0 and seed >= 0")


def train_step(model: nn.Module, batch: Batch, optimiser: torch.optim.Optimizer) -> float:
    """One gradient step on ``batch``; returns the loss before the step."""
    model.train()
    loss = model.loss(batch)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return float(loss.detach())


@torch.no_grad()
def scores(model: nn.Module, arrays: DetectorArrays) -> dict[str, Any]:
    """Precision, recall, F1 per relation at truth > 0.5, over all atoms (unseen objects'
    predicted false, as 0.5 is) and over seen objects' atoms; macro F1 of each."""
    model.eval()
    batch = Batch.of(arrays)
    pair, clear = (t.numpy() for t in model.truths(batch.features, batch.seen))
    m = arrays.seen.shape[1]
    present = np.arange(m)[None, :] < arrays.num_objects[:, None]
    seen = arrays.seen
    off = ~np.eye(m, dtype=bool)
    out: dict[str, Any] = {"relations": {}}
    for scope, valid1 in (("all", present), ("seen", seen)):
        valid2 = valid1[:, :, None] & valid1[:, None, :] & off
        both_seen = seen[:, :, None] & seen[:, None, :]
        rels = {}
        for k, rel in enumerate(PAIR_RELATIONS):
            pred = (pair[..., k] > 0.5) & both_seen
            rels[rel.value] = (pred[valid2], arrays.pairs[..., k][valid2])
        rels[Relation.CLEAR.value] = (((clear > 0.5) & seen)[valid1], arrays.clear[valid1])
        for name, (pred, lab) in rels.items():
            p, r, f = (float(v) for v in precision_recall_f1(pred, lab))
            out["relations"].setdefault(name, {})[scope] = {"precision": p, "recall": r, "f1": f,
                                                           "positives": int(lab.sum()), "atoms": int(lab.size)}
        out[f"macro_f1_{scope}"] = float(np.mean([out["relations"][n][scope]["f1"] for n in rels]))
    out["seen_share"] = float(seen.sum() / max(present.sum(), 1))
    if model.kind == "ltn":  # in chunks: the support axiom's triples grow as the cube of the objects
        chunks = [Batch.of(arrays, np.arange(s, min(s + AXIOM_CHUNK, len(arrays))))
                  for s in range(0, len(arrays), AXIOM_CHUNK)]
        sats = [(model.axiom_satisfaction(b), len(b.seen)) for b in chunks if int(b.seen.sum()) >= 2]
        out["axiom_satisfaction"] = float(np.average([v for v, _ in sats], weights=[w for _, w in sats]))
    return out


def train_baseline(config: BaselineTrainConfig, data: str | Path, out: str | Path,
                   progress: bool = True, features_cache: str | Path | None = None) -> dict[str, Any]:
    """Train ``config.model`` on the data set at ``data``, write the checkpoint to
    ``out`` and return its metadata; ``features_cache``: an ``.npz`` the detector's arrays
    are read from or written to (:func:`.data.split_arrays`)."""
    t_start = time.perf_counter()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    dataset = SceneDataset(data)
    detector = RGBDTranslator(DETECTOR)
    train_idx = dataset.split("train")
    if config.max_train_scenes:
        train_idx = train_idx[:config.max_train_scenes]
    t0 = time.perf_counter()
    splits = split_arrays(dataset, {"train": train_idx, "val": dataset.split("val"), "test": dataset.split("test")},
                          detector, features_cache, progress)
    features_s = time.perf_counter() - t0
    train = splits["train"]
    if train is None:
        raise ValueError(f"{data} has no training scenes")
    model = build_model(config.model)
    model.norm.fit(torch.as_tensor(train.features), torch.as_tensor(train.seen))
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    history, best, best_state, best_epoch = [], -1.0, None, 0
    t_train = time.perf_counter()
    stopped = "epochs"
    for epoch in range(1, config.epochs + 1):
        order = rng.permutation(len(train))
        batches = (Batch.of(train, order[s:s + config.batch_size]) for s in range(0, len(order), config.batch_size))
        if config.permute_objects:
            batches = (b.permuted(generator) for b in batches)
        losses = [train_step(model, b, optimiser) for b in batches if int(b.seen.sum()) >= 2]
        val = scores(model, splits["val"]) if splits["val"] is not None else None
        f1 = val["macro_f1_seen"] if val is not None else -float(np.mean(losses))
        history.append({"epoch": epoch, "loss": float(np.mean(losses)), "val_macro_f1_seen": f1 if val else None,
                        "seconds": time.perf_counter() - t_train})
        if progress:
            print(f"epoch {epoch}: loss {np.mean(losses):.4f}" + (f", val macro F1 (seen) {f1:.3f}" if val else ""))
        if f1 > best:
            best, best_state, best_epoch = f1, copy.deepcopy(model.state_dict()), epoch
        if config.time_limit_min and time.perf_counter() - t_train > 60 * config.time_limit_min:
            stopped = "time limit"
            break
    model.load_state_dict(best_state)
    meta: dict[str, Any] = {
        "train_config": dataclasses.asdict(config),
        "dataset": {"path": str(data), "generation": dataset.config.to_dict(),
                    "scenes": {name: 0 if a is None else len(a) for name, a in splits.items()}},
        "detector": "rgbd (measured boxes: baselines.features.DETECTOR, shipped identity model)",
        "features_seconds": features_s,  # ~0 when read from the cache
        "train_seconds": time.perf_counter() - t_train,
        "epochs_run": len(history), "best_epoch": best_epoch, "stopped": stopped, "history": history,
    }
    if splits["test"] is not None:
        meta["test"] = scores(model, splits["test"])
    meta["total_seconds"] = time.perf_counter() - t_start
    save_baseline(out, model, meta)
    return meta
