"""Training the learned translator, then fitting its decision settings (the torch work of
``nesy-maniskill train``).

``L = L_det + 2.0 L_rel`` (:mod:`~nesy_maniskill.perception.learned.losses`), Adam,
batches of 32, learning rate halved at two milestones, early stopping on the
validation macro F1 (five relations, threshold 0.5, atoms over seen objects) with
patience 10; the best epoch's weights are kept. Afterwards, on validation scenes run
through the translator as on the robot: per-relation temperature scaling, then
F1-optimal thresholds; test scenes give the metrics saved in the checkpoint.

The settings and the two presets are in :mod:`.config`; the command is :mod:`.train`.
"""

from __future__ import annotations

import copy
import dataclasses
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from nesy_maniskill.perception.learned.checkpoint import Checkpoint, save_checkpoint
from nesy_maniskill.perception.learned.config import TrainConfig
from nesy_maniskill.perception.learned.losses import (
    Targets,
    detection_loss,
    relation_loss,
    total_loss,
)
from nesy_maniskill.perception.learned.model import (
    PAIR_RELATIONS,
    RelationNet,
    count_parameters,
    forward_matched,
)
from nesy_maniskill.perception.learned.reading import (
    DatasetError,
    SceneDataset,
    TrainArrays,
    load_arrays,
    training_indices,
)
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.thresholds import precision_recall_f1


# ---------------------------------------------------------------------- batches
def _batch(arrays: TrainArrays, rows: np.ndarray, device: torch.device) -> tuple[torch.Tensor, Targets, torch.Tensor]:
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a[rows])).to(device)  # noqa: E731
    targets = Targets(
        boxes=t(arrays.boxes), valid=t(arrays.valid), pairs=t(arrays.pairs).float(),
        clear=t(arrays.clear).float(), num_objects=t(arrays.num_objects),
    )
    return t(arrays.images), targets, t(arrays.points)


@torch.no_grad()
def validation_f1(
    model: RelationNet, arrays: TrainArrays, device: torch.device, batch_size: int = 32
) -> dict[str, float]:
    """F1 per relation at 0.5 over the atoms of seen objects, and their mean (``macro``)."""
    model.eval()
    preds: dict[Relation, list[np.ndarray]] = {r: [] for r in (*PAIR_RELATIONS, Relation.CLEAR)}
    labels: dict[Relation, list[np.ndarray]] = {r: [] for r in preds}
    for start in range(0, len(arrays), batch_size):
        rows = np.arange(start, min(start + batch_size, len(arrays)))
        images, targets, points = _batch(arrays, rows, device)
        out = forward_matched(model, images, targets.boxes, targets.valid, points)
        pair = torch.sigmoid(out.pair_logits).cpu().numpy()
        clear = torch.sigmoid(out.clear_logits).cpu().numpy()
        valid = arrays.valid[rows]
        eye = np.eye(valid.shape[1], dtype=bool)
        mask = valid[:, :, None] & valid[:, None, :] & ~eye
        for k, rel in enumerate(PAIR_RELATIONS):
            p = pair[..., k]
            if rel.symmetric:
                p = (p + p.transpose(0, 2, 1)) / 2
            preds[rel].append(p[mask] > 0.5)
            labels[rel].append(arrays.pairs[rows][..., k][mask])
        preds[Relation.CLEAR].append(clear[valid] > 0.5)
        labels[Relation.CLEAR].append(arrays.clear[rows][valid])
    out_f1 = {}
    for rel in preds:
        _, _, f1 = precision_recall_f1(np.concatenate(preds[rel]), np.concatenate(labels[rel]))
        out_f1[rel.value] = float(f1)
    out_f1["macro"] = float(np.mean([out_f1[r.value] for r in preds]))
    return out_f1


# ---------------------------------------------------------------------- training
@dataclass(frozen=True, eq=False)
class TrainResult:
    checkpoint: Checkpoint
    metadata: dict[str, Any]


def train(
    config: TrainConfig,
    data: str | Path,
    out: str | Path,
    device: str = "cpu",
    progress: bool = True,
    posthoc: bool = True,
) -> TrainResult:
    """Train on ``data``, keep the best epoch, fit the decision settings, save to ``out``.

    ``out`` is written after every improving epoch too (without thresholds and
    calibration), so an interrupted run still leaves its best model behind.
    """
    dev = torch.device(device)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    ds = SceneDataset(data)
    empty = [s for s in ("train", "val", "test") if not ds.split(s)]
    if empty:
        raise DatasetError(f"{data} has no scenes in split(s) {empty}; generate more scenes")
    train_scenes = ds.split("train")
    if config.max_train_scenes:
        train_scenes = train_scenes[: config.max_train_scenes]
    train_rows = training_indices(ds, train_scenes)
    t_load = time.perf_counter()
    train_arr = load_arrays(ds, train_rows, config.image_size, PAIR_RELATIONS)
    val_arr = load_arrays(ds, ds.split("val"), config.image_size, PAIR_RELATIONS)
    load_seconds = time.perf_counter() - t_load

    model = RelationNet(config.model).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, list(config.lr_milestones), config.lr_gamma)
    meta: dict[str, Any] = {
        "train_config": config.to_dict(),
        "dataset": {
            "root": str(Path(data)),
            "generation": ds.config.to_dict(),
            "stats": ds.manifest.get("stats", {}),
            "train_scenes": len(train_scenes),
            "train_samples_per_epoch": len(train_rows),
            "val_scenes": len(ds.split("val")),
            "test_scenes": len(ds.split("test")),
        },
        "parameters": count_parameters(model),
        "environment": {"torch": str(torch.__version__), "device": str(dev),
                        "threads": torch.get_num_threads(), "machine": platform.machine()},
        "load_seconds": load_seconds,
        "history": [],
    }
    best_f1, best_epoch, best_state = -1.0, 0, copy.deepcopy(model.state_dict())
    t0 = time.perf_counter()
    stopped = "epochs"
    for epoch in range(1, config.epochs + 1):
        model.train()
        t_epoch = time.perf_counter()
        perm = rng.permutation(len(train_arr))
        sums = np.zeros(3)
        batches = range(0, len(perm), config.batch_size)
        bar = tqdm(batches, desc=f"epoch {epoch}/{config.epochs}", disable=not progress, unit="batch")
        for start in bar:
            images, targets, points = _batch(train_arr, perm[start:start + config.batch_size], dev)
            out_m = forward_matched(model, images, targets.boxes, targets.valid, points)
            det = detection_loss(out_m.boxes, out_m.objectness, out_m.slots, targets)
            rel = relation_loss(out_m.pair_logits, out_m.clear_logits, targets, config.loss)
            loss = total_loss(det, rel, config.loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sums += [loss.item(), det.item(), rel.item()]
            bar.set_postfix(loss=f"{sums[0] / (start // config.batch_size + 1):.3f}")
        lr = opt.param_groups[0]["lr"]
        sched.step()
        train_seconds = time.perf_counter() - t_epoch
        val = validation_f1(model, val_arr, dev, config.batch_size)
        n_b = max(len(batches), 1)
        meta["history"].append({
            "epoch": epoch, "loss": sums[0] / n_b, "det": sums[1] / n_b, "rel": sums[2] / n_b,
            "lr": lr, "val_f1": val, "train_seconds": train_seconds,
            "seconds": time.perf_counter() - t_epoch,
        })
        print(f"epoch {epoch}: loss {sums[0] / n_b:.4f} (det {sums[1] / n_b:.4f}, rel "
              f"{sums[2] / n_b:.4f}) val macro F1 {val['macro']:.3f} {train_seconds:.0f} s",
              flush=True)
        if val["macro"] > best_f1:
            best_f1, best_epoch = val["macro"], epoch
            best_state = copy.deepcopy(model.state_dict())
            meta.update(best_epoch=best_epoch, best_val_f1=best_f1)
            save_checkpoint(out, Checkpoint(model, config.image_size, metadata=meta))
        if epoch - best_epoch >= config.patience:
            stopped = "early_stopping"
            break
        if config.time_limit_min and time.perf_counter() - t0 > 60 * config.time_limit_min:
            stopped = "time_limit"
            break
    model.load_state_dict(best_state)
    model.eval()
    hist = meta["history"]
    meta.update(
        stopped=stopped, epochs_run=len(hist), train_wall_seconds=time.perf_counter() - t0,
        epoch_train_seconds_mean=float(np.mean([h["train_seconds"] for h in hist])),
        best_epoch=best_epoch, best_val_f1=best_f1,
    )
    checkpoint = Checkpoint(model, config.image_size, metadata=meta)
    if posthoc:
        checkpoint = fit_and_score(checkpoint, ds, progress)
    save_checkpoint(out, checkpoint)
    return TrainResult(checkpoint, checkpoint.metadata)


def fit_and_score(checkpoint: Checkpoint, ds: SceneDataset, progress: bool = True) -> Checkpoint:
    """Fit temperatures and thresholds on validation, score the test split (module doc)."""
    from nesy_maniskill.perception.learned.checkpoint_translator import postprocess
    from nesy_maniskill.perception.learned.evaluate import (
        detection_quality,
        fit_posthoc,
        score,
        translate_scenes,
    )
    from nesy_maniskill.perception.learned.translator import LearnedTranslator

    t0 = time.perf_counter()
    translator = LearnedTranslator.from_checkpoint(checkpoint)
    val_raw, val_truth = translate_scenes(translator, ds, ds.split("val"), progress=progress, desc="val")
    fit = fit_posthoc(translator, val_raw, val_truth)
    geometry = checkpoint.on_geometry
    t1 = time.perf_counter()
    test_raw, test_truth = translate_scenes(translator, ds, ds.split("test"), progress=progress, desc="test")
    per_frame = (time.perf_counter() - t1) / max(len(test_raw), 1)

    def final(raw: list) -> list:
        return [postprocess(b, fit.calibrator, geometry) for b in raw]

    meta = dict(checkpoint.metadata)
    meta["val"] = score(final(val_raw), val_truth, fit.thresholds, raw=val_raw)
    meta["test"] = score(final(test_raw), test_truth, fit.thresholds, raw=test_raw)
    meta["test_ms_per_frame"] = 1000 * per_frame
    test_arrays = load_arrays(ds, ds.split("test"), checkpoint.image_size, PAIR_RELATIONS)
    meta["test_detection"] = detection_quality(checkpoint.model, test_arrays)
    meta["posthoc_seconds"] = time.perf_counter() - t0
    return dataclasses.replace(
        checkpoint, thresholds=fit.thresholds, calibrator=fit.calibrator, metadata=meta
    )

