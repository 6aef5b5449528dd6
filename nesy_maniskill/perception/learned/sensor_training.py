"""Fine-tuning ``learned-rgbd`` from the shipped ``learned`` network, then its post-hoc fit.

Training starts from the privileged network's weights (its backbone, queries, detection
head and GNN are trained; :func:`.sensor_model.init_from_learned`) plus a fresh identity
head. The backbone is frozen and its feature maps are computed once per image
(:func:`backbone_features`): on a shared 2-core CPU the backward pass through ResNet-18 is
most of a step's cost, and the from-scratch backbone already separates the objects well
enough for the privileged network's detection; what is new (naming each query, boxes
good enough to take depth from, relations from box depth) lives in the query decoder and
the heads, which are fine-tuned. Loss per batch, with DETR's matching of queries to the
true objects (:func:`.sensor_model.forward_train`):
``L = L_det + rel_weight * L_rel + identity_weight * L_id``, ``L_det`` and ``L_rel`` as
for ``learned`` (:mod:`.losses`; relations over the objects whose matched box holds depth
points) and ``L_id`` the cross-entropy of the matched queries' identities. Adam (the
pretrained parts at ``lr``, the new identity head at ``head_lr``), learning rates halved at 60 % and 80 % of the epochs; the
best epoch by the mean of the validation macro F1 and identity accuracy is kept.

Post-hoc, on validation frames translated exactly as on the robot: the identity Platt
scaling (the target: the query's box-depth point lies on the object it was named, i.e.
within ``IDENTITY_MARGIN`` of its true AABB and nearer to it than to any other), then the
relation temperatures and the thresholds; the test split gives the scores saved in the
checkpoint.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sklearn.linear_model import LogisticRegression

from nesy_maniskill.learning.checkpoint import CheckpointError
from nesy_maniskill.perception.learned.checkpoint import load_checkpoint
from nesy_maniskill.perception.learned.checkpoint_translator import postprocess
from nesy_maniskill.perception.learned.config import LossConfig, scaled_milestones
from nesy_maniskill.perception.learned.evaluate import score
from nesy_maniskill.perception.learned.losses import Targets, detection_loss, relation_loss
from nesy_maniskill.perception.learned.model import PAIR_RELATIONS, count_parameters
from nesy_maniskill.perception.learned.reading import DatasetError, SceneDataset, training_indices
from nesy_maniskill.perception.learned.sensor_checkpoint import (
    IdentityCalibration,
    SensorCheckpoint,
    load_sensor_checkpoint,
    save_sensor_checkpoint,
)
from nesy_maniskill.perception.learned.sensor_model import (
    SensorRelationNet,
    forward_train,
    identity_loss,
    init_from_learned,
)
from nesy_maniskill.perception.learned.sensor_reading import (
    SensorArrays,
    load_sensor_arrays,
    sensor_scene,
)
from nesy_maniskill.perception.learned.sensor_translator import (
    LearnedRGBDConfig,
    LearnedRGBDTranslator,
    Perception,
)
from nesy_maniskill.perception.learned.translator import DEFAULT_CHECKPOINT as LEARNED_CHECKPOINT
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.calibration import ece, fit_calibrator
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.thresholds import fit_thresholds, precision_recall_f1

IDENTITY_MARGIN = 0.02
"""Metres: how far from an object's true AABB its box-depth point may lie and still be it."""


@dataclass(frozen=True)
class SensorTrainConfig:
    """A fine-tuning run (``time_limit_min`` 0: none; ``init`` empty: the shipped ``learned``)."""

    epochs: int = 30
    batch_size: int = 32
    lr: float = 5e-5
    head_lr: float = 2e-3
    identity_weight: float = 1.0
    patience: int = 6
    time_limit_min: float = 30.0
    seed: int = 0
    init: str = ""
    loss: LossConfig = field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "patience"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not (self.lr > 0 and self.head_lr > 0 and self.identity_weight >= 0 and self.time_limit_min >= 0):
            raise ValueError("need lr > 0, head_lr > 0, identity_weight >= 0, time_limit_min >= 0")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _batch(arrays: SensorArrays, feats: torch.Tensor, rows: np.ndarray
           ) -> tuple[torch.Tensor, Targets, torch.Tensor, SensorArrays]:
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a[rows]))  # noqa: E731
    targets = Targets(boxes=t(arrays.boxes), valid=t(arrays.valid), pairs=t(arrays.pairs).float(),
                      clear=t(arrays.clear).float(), num_objects=t(arrays.num_objects))
    return feats[torch.from_numpy(rows)].float(), targets, t(arrays.model_index), arrays.take(rows)


@torch.no_grad()
def backbone_features(model: SensorRelationNet, images: np.ndarray, batch_size: int = 32) -> torch.Tensor:
    """(K, 512, h, w) fp16 feature maps of the frozen backbone (eval mode), computed once."""
    model.net.backbone.eval()
    out = [model.features(torch.from_numpy(images[s:s + batch_size])).half()
           for s in range(0, len(images), batch_size)]
    return torch.cat(out)


@torch.no_grad()
def validate(model: SensorRelationNet, arrays: SensorArrays, feats: torch.Tensor,
             batch_size: int = 32) -> dict[str, float]:
    """Matched as in training: macro F1 at 0.5 over the related objects, and the share of
    seen objects whose matched query's top identity is right."""
    model.eval()
    preds: dict[str, list] = {r.value: [] for r in (*PAIR_RELATIONS,)} | {"Clear": []}
    labels: dict[str, list] = {k: [] for k in preds}
    right, total = 0, 0
    for start in range(0, len(arrays), batch_size):
        rows = np.arange(start, min(start + batch_size, len(arrays)))
        fmap, targets, ids, part = _batch(arrays, feats, rows)
        out = forward_train(model, fmap, targets.boxes, ids, targets.valid, part.grids)
        top = torch.take_along_dim(out.id_logits.argmax(-1), out.slots, dim=1)
        right += int(((top == ids) & targets.valid).sum())
        total += int(targets.valid.sum())
        valid = out.rel_valid.numpy()
        mask = valid[:, :, None] & valid[:, None, :] & ~np.eye(valid.shape[1], dtype=bool)
        pair = torch.sigmoid(out.pair_logits).numpy()
        for k, rel in enumerate(PAIR_RELATIONS):
            p = pair[..., k]
            if rel.symmetric:
                p = (p + p.transpose(0, 2, 1)) / 2
            preds[rel.value].append(p[mask] > 0.5)
            labels[rel.value].append(part.pairs[..., k][mask])
        preds["Clear"].append(torch.sigmoid(out.clear_logits).numpy()[valid] > 0.5)
        labels["Clear"].append(part.clear[valid])
    f1 = {k: float(precision_recall_f1(np.concatenate(preds[k]), np.concatenate(labels[k]))[2]) for k in preds}
    f1["macro"] = float(np.mean(list(f1.values())))
    f1["identity_accuracy"] = right / max(total, 1)
    return f1


def train_rgbd(config: SensorTrainConfig, data: str | Path, out: str | Path, progress: bool = True) -> SensorCheckpoint:
    """Fine-tune on ``data``, keep the best epoch, fit the post-hoc settings, save to ``out``."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    ds = SceneDataset(data)
    empty = [s for s in ("train", "val", "test") if not ds.split(s)]
    if empty:
        raise DatasetError(f"{data} has no scenes in split(s) {empty}; generate more scenes")
    model, size = initial_model(config.init)
    t_load = time.perf_counter()
    train_arr = load_sensor_arrays(ds, training_indices(ds, ds.split("train")), size, PAIR_RELATIONS)
    val_arr = load_sensor_arrays(ds, ds.split("val"), size, PAIR_RELATIONS)
    meta: dict[str, Any] = {
        "train_config": config.to_dict(), "init": str(config.init or LEARNED_CHECKPOINT),
        "dataset": {"root": str(Path(data)), "generation": ds.config.to_dict(),
                    "stats": ds.manifest.get("stats", {}), "train_samples_per_epoch": len(train_arr),
                    **{f"{s}_scenes": len(ds.split(s)) for s in ("train", "val", "test")}},
        "parameters": count_parameters(model), "threads": torch.get_num_threads(),
        "load_seconds": time.perf_counter() - t_load, "history": [],
    }
    for p in model.net.backbone.parameters():
        p.requires_grad_(False)
    t_feat = time.perf_counter()
    train_feats = backbone_features(model, train_arr.images)
    val_feats = backbone_features(model, val_arr.images)
    meta["feature_seconds"] = time.perf_counter() - t_feat
    tuned = [p for name, p in model.net.named_parameters() if not name.startswith("backbone.")]
    head = list(model.identity_head.parameters())
    opt = torch.optim.Adam([{"params": tuned, "lr": config.lr},
                            {"params": head, "lr": config.head_lr}])
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, list(scaled_milestones(config.epochs)), 0.5)
    best, best_epoch, best_state = -1.0, 0, copy.deepcopy(model.state_dict())
    t0 = time.perf_counter()
    over = lambda: config.time_limit_min and time.perf_counter() - t0 > 60 * config.time_limit_min  # noqa: E731
    for epoch in range(1, config.epochs + 1):
        model.train()
        model.net.backbone.eval()  # frozen: its batch-norm statistics stay the trained ones
        t_epoch = time.perf_counter()
        perm = rng.permutation(len(train_arr))
        sums, n_b = np.zeros(4), 0
        for start in range(0, len(perm), config.batch_size):
            fmap, targets, ids, part = _batch(train_arr, train_feats, perm[start:start + config.batch_size])
            o = forward_train(model, fmap, targets.boxes, ids, targets.valid, part.grids)
            det = detection_loss(o.boxes, o.objectness, o.slots, targets)
            rel = relation_loss(o.pair_logits, o.clear_logits, dataclasses.replace(targets, valid=o.rel_valid),
                                config.loss)
            idl = identity_loss(o.id_logits, o.slots, ids, targets.valid)
            loss = det + config.loss.rel_weight * rel + config.identity_weight * idl
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sums += [loss.item(), det.item(), rel.item(), idl.item()]
            n_b += 1
            if over():
                break
        sched.step()
        val = validate(model, val_arr, val_feats, config.batch_size)
        sel = (val["macro"] + val["identity_accuracy"]) / 2
        meta["history"].append({"epoch": epoch, "loss": sums[0] / n_b, "det": sums[1] / n_b,
                                "rel": sums[2] / n_b, "identity": sums[3] / n_b, "batches": n_b,
                                "val": val, "seconds": time.perf_counter() - t_epoch})
        if progress:
            print(f"epoch {epoch}: loss {sums[0] / n_b:.4f} (det {sums[1] / n_b:.3f} rel {sums[2] / n_b:.3f} "
                  f"id {sums[3] / n_b:.3f}) val F1 {val['macro']:.3f} identity {val['identity_accuracy']:.3f} "
                  f"{time.perf_counter() - t_epoch:.0f} s", flush=True)
        if sel > best:
            best, best_epoch, best_state = sel, epoch, copy.deepcopy(model.state_dict())
            meta.update(best_epoch=epoch, best_val=val)
            save_sensor_checkpoint(out, SensorCheckpoint(model, size, metadata=meta))
        if epoch - best_epoch >= config.patience or over():
            break
    model.load_state_dict(best_state)
    model.eval()
    meta.update(epochs_run=len(meta["history"]), train_wall_seconds=time.perf_counter() - t0)
    checkpoint = fit_and_score(SensorCheckpoint(model, size, metadata=meta), ds, relation_priors(train_arr),
                               progress)
    save_sensor_checkpoint(out, checkpoint)  # refused over the shipping limit
    return checkpoint


def initial_model(init: str) -> tuple[SensorRelationNet, int]:
    """The network to fine-tune and its input size: from a ``learned-rgbd`` checkpoint as it
    is, or from a ``learned`` one (default: the shipped one) with a fresh identity head."""
    path = Path(init) if init else LEARNED_CHECKPOINT
    try:
        previous = load_sensor_checkpoint(path)
        return previous.model, previous.image_size
    except CheckpointError:
        learned = load_checkpoint(path)
    model = SensorRelationNet(learned.model.config)
    init_from_learned(model, learned.model)
    return model, learned.image_size


def overall_ece(beliefs: list, truths: list) -> float:
    """ECE over every atom of every relation together (as the perception bench reports it)."""
    pairs = paired_arrays(beliefs, truths)
    return ece(np.concatenate([p for p, _ in pairs.values()]), np.concatenate([y for _, y in pairs.values()]))


# ---------------------------------------------------------------------- post-hoc
def identity_correct(p: Perception, aabb_lo: np.ndarray, aabb_hi: np.ndarray) -> np.ndarray:
    """(M,) whether each object's box-depth point lies on it (module docstring); False
    where there is no point."""
    pts = np.asarray(p.points)
    m = len(pts)
    ok = np.isfinite(pts).all(1)
    gap = np.maximum(np.maximum(aabb_lo[None] - pts[:, None], pts[:, None] - aabb_hi[None]), 0.0)
    dist = np.where(ok[:, None], np.linalg.norm(gap, axis=-1), np.inf)  # (M, M): point k to AABB j
    own = dist[np.arange(m), np.arange(m)]
    return ok & (np.argmin(dist, axis=1) == np.arange(m)) & (own <= IDENTITY_MARGIN)


def _run(tr: LearnedRGBDTranslator, ds: SceneDataset, split: str, progress: bool):
    from tqdm import tqdm

    frames, dets, truths, seconds = [], [], [], 0.0
    for i in tqdm(ds.split(split), desc=split, disable=not progress, unit="scene"):
        frame, truth = sensor_scene(ds, i)
        t = time.perf_counter()
        dets.append(tr.detect(frame))
        seconds += time.perf_counter() - t
        frames.append(frame)
        truths.append(truth)
    return frames, dets, truths, seconds


def identity_scores(perceptions: list[Perception], truths: list, min_pixels: int) -> dict[str, float]:
    """Identity accuracy of accepted objects, their share of the visible ones, and the ECE
    of the calibrated identity confidence over every assigned object."""
    acc, vis, conf, corr = 0, 0, [], []
    right = 0
    for p, t in zip(perceptions, truths, strict=True):
        c = identity_correct(p, t.aabb_lo, t.aabb_hi)
        acc += int(p.accepted.sum())
        right += int((c & p.accepted).sum())
        vis += int((t.pixels >= min_pixels).sum())
        has = p.query >= 0
        conf.append(p.confidence[has])
        corr.append(c[has])
    return {"identity_accuracy": right / max(acc, 1), "accepted": acc, "visible": vis,
            "coverage": acc / max(vis, 1), "identity_ece": ece(np.concatenate(conf), np.concatenate(corr))}


MIN_CONFIDENCES = (0.05, 0.1, 0.2, 0.3, 0.5)
"""Candidates for the confidence below which an object is unseen, chosen on validation."""


def relation_priors(arrays: SensorArrays) -> dict[str, float]:
    """Each relation's rate of truth over the atoms of the seen objects of ``arrays``."""
    valid = arrays.valid
    mask = valid[:, :, None] & valid[:, None, :] & ~np.eye(valid.shape[1], dtype=bool)
    out = {rel.value: float(arrays.pairs[..., k][mask].mean()) for k, rel in enumerate(PAIR_RELATIONS)}
    out[Relation.CLEAR.value] = float(arrays.clear[valid].mean())
    return out


def fit_and_score(checkpoint: SensorCheckpoint, ds: SceneDataset, priors: dict[str, float],
                  progress: bool = True) -> SensorCheckpoint:
    """On validation: the identity Platt scaling, then per candidate ``min_confidence`` the
    relation temperatures, keeping the candidate with the lowest ECE over all atoms; then
    the thresholds. Scores on test."""
    t0 = time.perf_counter()
    tr = LearnedRGBDTranslator.from_checkpoint(checkpoint, LearnedRGBDConfig(calibrate=False, validate_on=False))
    frames, dets, truths, _ = _run(tr, ds, "val", progress)
    val_states = [t.state for t in truths]
    tr.identity = IdentityCalibration(1.0, 0.0, 0.0, priors)
    first = [tr.interpret(f, d) for f, d in zip(frames, dets, strict=True)]
    s = np.concatenate([p.score[p.query >= 0] for p in first])
    y = np.concatenate([identity_correct(p, t.aabb_lo, t.aabb_hi)[p.query >= 0]
                        for p, t in zip(first, truths, strict=True)])
    s = np.clip(s, 1e-6, 1 - 1e-6)
    a, b = 1.0, 0.0  # all right (or all wrong) on validation: the raw score is all there is
    if len(np.unique(y)) == 2:
        fit = LogisticRegression(C=1e4).fit(np.log(s / (1 - s))[:, None], y)
        a, b = float(fit.coef_[0, 0]), float(fit.intercept_[0])
    best = None
    for c in MIN_CONFIDENCES:
        tr.identity = IdentityCalibration(a, b, c, priors)
        raw = [tr.interpret(f, d).belief for f, d in zip(frames, dets, strict=True)]
        calibrator = fit_calibrator(raw, val_states, method="temperature")
        e = overall_ece([postprocess(r, calibrator, checkpoint.on_geometry) for r in raw], val_states)
        if best is None or e < best[0]:
            best = (e, c, calibrator)
    _, c, calibrator = best
    identity = tr.identity = IdentityCalibration(a, b, c, priors)
    val_p = [tr.interpret(f, d) for f, d in zip(frames, dets, strict=True)]
    val_raw = [p.belief for p in val_p]
    val_final = [postprocess(r, calibrator, checkpoint.on_geometry) for r in val_raw]
    thresholds = fit_thresholds(val_final, val_states)
    t_frames, t_dets, t_truths, det_seconds = _run(tr, ds, "test", progress)
    t1 = time.perf_counter()
    test_p = [tr.interpret(f, d) for f, d in zip(t_frames, t_dets, strict=True)]
    per_frame = (det_seconds + time.perf_counter() - t1) / max(len(t_frames), 1)
    test_raw = [p.belief for p in test_p]
    test_final = [postprocess(r, calibrator, checkpoint.on_geometry) for r in test_raw]
    test_states = [t.state for t in t_truths]
    meta = dict(checkpoint.metadata)
    mp = ds.config.min_pixels
    meta["val"] = score(val_final, val_states, thresholds, raw=val_raw) | identity_scores(val_p, truths, mp)
    meta["test"] = score(test_final, test_states, thresholds, raw=test_raw) | identity_scores(test_p, t_truths, mp)
    meta["val"]["overall_ece"] = overall_ece(val_final, val_states)
    meta["test"]["overall_ece"] = overall_ece(test_final, test_states)
    meta["test_ms_per_frame"] = 1000 * per_frame
    meta["posthoc_seconds"] = time.perf_counter() - t0
    return dataclasses.replace(checkpoint, thresholds=thresholds, calibrator=calibrator, identity=identity,
                               metadata=meta)
