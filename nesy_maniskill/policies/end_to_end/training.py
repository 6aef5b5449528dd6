"""Behaviour cloning of the oracle's demonstrations (``nesy-maniskill train --model end-to-end``).

The paper's end-to-end baseline is trained by imitation ("ResNet + LSTM imitation"); so
is ours: cross-entropy on the three heads (kind on every decision, object where the
oracle did not stop, target where it placed, teacher-forced on the demonstrated object),
the episodes fed whole to the LSTM with the demonstrated history.

What the CPU allows shapes the recipe. The encoder starts from the ResNet-18 backbone
of the shipped ``learned-rgbd`` checkpoint (trained from scratch in this project on our
own noisy, domain-randomised renders: no ImageNet weights are involved); its stem to
layer3 stay frozen and their features are computed once per image, layer4, the LSTM and the
heads are trained (``train_layer4``; without it the whole encoder is frozen and only
the image reduction, the LSTM and the heads learn, for a fraction of the cost). The
frozen part's features are cached, so a few hundred demonstrations train for tens of
epochs within the budget on one core. The cost: no image augmentation (the data's own
domain randomization is the only variety).

Held-out episodes (``DemoConfig.val_every``) give per-head validation accuracy after
every epoch; the best epoch by whole-decision accuracy is kept.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
import torch.nn.functional as F

from nesy_maniskill.learning.checkpoint import (
    CheckpointError,
    half_weights,
    load_weights,
    read_checkpoint,
    write_checkpoint,
)
from nesy_maniskill.policies.end_to_end.demos import KINDS, DemoConfig, read_manifest, shard_name
from nesy_maniskill.policies.end_to_end.model import E2EConfig, E2ENet, Steps, init_encoder_from

FORMAT = "nesy-maniskill-end-to-end"
VERSION = 1
DEFAULT_BACKBONE = Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "learned_rgbd.pt"
STOP, PLACE = KINDS.index("stop"), KINDS.index("place")


@dataclass(frozen=True)
class E2ETrainConfig:
    """Training settings (stored in the checkpoint's metadata)."""

    epochs: int = 40
    batch_episodes: int = 16
    lr: float = 5e-4
    weight_decay: float = 1e-4
    time_limit_min: float | None = None
    seed: int = 0
    max_train_episodes: int | None = None
    train_layer4: bool = True
    """Fine-tune the ResNet's layer4 (else the whole encoder is frozen and only the image
    reduction, the LSTM and the heads learn: far cheaper, cached once per image)."""
    backbone: str | None = str(DEFAULT_BACKBONE)
    """A checkpoint whose ``net.backbone.*`` initialises the encoder; None: from scratch."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if self.time_limit_min is not None and not self.time_limit_min > 0:
            raise ValueError(f"time_limit_min must be > 0, got {self.time_limit_min}")
        if self.max_train_episodes is not None and self.max_train_episodes < 1:
            raise ValueError(f"max_train_episodes must be >= 1, got {self.max_train_episodes}")


# ---------------------------------------------------------------------- data
@dataclass(frozen=True, eq=False)
class DemoSet:
    """A demo set in memory: per decision ``rgb`` (N, H, W, 3), ``action`` (N, 3),
    ``previous`` (N, 4); per episode ``start``, ``length``, ``models`` (E, MAX_OBJECTS),
    ``goal`` (E, G, 3), ``val`` (held out), ``success`` (the oracle's)."""

    rgb: np.ndarray
    action: np.ndarray
    previous: np.ndarray
    start: np.ndarray
    length: np.ndarray
    models: np.ndarray
    goal: np.ndarray
    val: np.ndarray
    success: np.ndarray
    config: DemoConfig

    @property
    def episodes(self) -> int:
        return len(self.start)


def read_demos(path: str | Path) -> DemoSet:
    """Load a complete demo set (``generate-data --demos``); a one-line error otherwise."""
    path = Path(path)
    manifest = read_manifest(path)
    if not manifest.get("complete"):
        raise ValueError(f"{path} is incomplete; rerun its generate-data --demos command to finish it")
    config = DemoConfig.from_dict(manifest["config"])
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("rgb", "action", "previous", "start", "length",
                                                          "models", "goal", "index", "success")}
    offset = 0
    for k in range(config.num_shards):
        with h5py.File(path / shard_name(k), "r") as f:
            for key in ("rgb", "action", "previous"):
                parts[key].append(f[key][()])
            for key in ("start", "length", "models", "goal", "index", "success"):
                parts[key].append(f[f"ep_{key}"][()])
            parts["start"][-1] = parts["start"][-1] + offset
            offset += f["action"].shape[0]
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    val = np.array([config.is_val(int(i)) for i in cat["index"]])
    return DemoSet(cat["rgb"], cat["action"], cat["previous"], cat["start"], cat["length"],
                   cat["models"], cat["goal"], val, cat["success"].astype(bool), config)


def batch_of(data: DemoSet, episodes: np.ndarray, images: torch.Tensor) -> tuple[Steps, torch.Tensor]:
    """Padded inputs of ``episodes`` (per-decision ``images`` rows: pixels or trunk
    features) and their (B, T, 3) action targets (-1 on padding)."""
    t = int(data.length[episodes].max())
    b = len(episodes)
    rows = np.zeros((b, t), dtype=np.int64)
    valid = np.zeros((b, t), dtype=bool)
    for i, e in enumerate(episodes):
        n = int(data.length[e])
        rows[i, :n] = data.start[e] + np.arange(n)
        valid[i, :n] = True
    target = np.where(valid[..., None], data.action[rows], -1)
    prev = np.where(valid[..., None], data.previous[rows], -1)
    steps = Steps(images[torch.from_numpy(rows)], torch.from_numpy(prev.astype(np.int64)),
                  torch.from_numpy(data.goal[episodes].astype(np.int64)),
                  torch.from_numpy(data.models[episodes].astype(np.int64)), torch.from_numpy(valid))
    return steps, torch.from_numpy(target.astype(np.int64))


def pixels(data: DemoSet) -> torch.Tensor:
    """All decisions' images as (N, 3, H, W) uint8."""
    return torch.from_numpy(np.ascontiguousarray(data.rgb.transpose(0, 3, 1, 2)))


@torch.no_grad()
def frozen_features(model: E2ENet, data: DemoSet, through_layer4: bool, chunk: int = 64) -> torch.Tensor:
    """The frozen part's features of every decision's image, computed once (fp16 to halve
    memory): stem to layer3, or to layer4 when the whole encoder is frozen."""
    model.eval()
    images = pixels(data)

    def run(x: torch.Tensor) -> torch.Tensor:
        f = model.trunk(x)
        return (model.encoder.layer4(f) if through_layer4 else f).half()

    return torch.cat([run(images[i:i + chunk]) for i in range(0, len(images), chunk)])


# ---------------------------------------------------------------------- loss and scores
def losses(model: E2ENet, steps: Steps, target: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The summed cross-entropy of the three heads, and the logits (for scoring)."""
    out, _ = model(steps)
    kind, obj, dest = target.unbind(-1)
    valid = steps.valid
    has_obj = valid & (kind != STOP)
    placed = valid & (kind == PLACE)
    tgt_logits = model.target_logits(out["h"], torch.where(has_obj, obj, -1), out["mask"])
    loss = F.cross_entropy(out["kind"][valid], kind[valid])
    if has_obj.any():
        loss = loss + F.cross_entropy(out["object"][has_obj], obj[has_obj])
    if placed.any():
        loss = loss + F.cross_entropy(tgt_logits[placed], dest[placed])
    return loss, {**out, "target": tgt_logits}


@torch.no_grad()
def score(model: E2ENet, data: DemoSet, episodes: np.ndarray, images: torch.Tensor) -> dict[str, float]:
    """Per-head accuracy on ``episodes`` with the demonstrated history: kind on every
    decision, object where the oracle named one, target where it placed (given the
    demonstrated object), and whole decisions (kind, object and target from the
    network's own choices all right)."""
    model.eval()
    hits = {"kind": [0, 0], "object": [0, 0], "target": [0, 0], "decision": [0, 0]}
    loss_sum = 0.0
    for i in range(0, len(episodes), 32):
        steps, target = batch_of(data, episodes[i:i + 32], images)
        loss, out = losses(model, steps, target)
        loss_sum += float(loss.detach()) * len(episodes[i:i + 32])
        kind, obj, dest = target.unbind(-1)
        valid = steps.valid
        pk, po = out["kind"].argmax(-1), out["object"].argmax(-1)
        pt = out["target"].argmax(-1)
        own = model.target_logits(out["h"], torch.where(pk != STOP, po, -1), out["mask"]).argmax(-1)
        right = (pk == kind) & ((kind == STOP) | (po == obj)) & ((kind != PLACE) | (own == dest))
        for name, mask, ok in (("kind", valid, pk == kind), ("object", valid & (kind != STOP), po == obj),
                               ("target", valid & (kind == PLACE), pt == dest), ("decision", valid, right)):
            hits[name][0] += int((ok & mask).sum())
            hits[name][1] += int(mask.sum())
    acc = {k: h / max(1, n) for k, (h, n) in hits.items()}
    return {**acc, "loss": loss_sum / max(1, len(episodes))}


# ---------------------------------------------------------------------- training
def train_e2e(config: E2ETrainConfig, data_dir: str | Path, out: str | Path,
              progress: bool = True) -> dict[str, Any]:
    """Train on the demo set in ``data_dir``, write the best epoch's checkpoint to ``out``;
    returns its metadata."""
    t_start = time.perf_counter()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    data = read_demos(data_dir)
    train_eps = np.flatnonzero(~data.val)
    val_eps = np.flatnonzero(data.val)
    if config.max_train_episodes is not None:
        train_eps = train_eps[: config.max_train_episodes]
    if len(train_eps) == 0 or len(val_eps) == 0:
        raise ValueError(f"{data_dir}: {len(train_eps)} training and {len(val_eps)} validation episodes; need both")
    model = E2ENet(E2EConfig(image_size=data.config.image_size))
    if config.backbone:
        init_encoder_from(model, torch.load(config.backbone, map_location="cpu", weights_only=True)["state_dict"])
    e = model.encoder
    frozen = [e.stem, e.layer1, e.layer2, e.layer3] + ([] if config.train_layer4 else [e.layer4])
    for module in frozen:
        module.requires_grad_(False)
    t0 = time.perf_counter()
    features = frozen_features(model, data, through_layer4=not config.train_layer4)
    features_s = time.perf_counter() - t0
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    history: list[dict[str, float]] = []
    best: dict[str, Any] = {"decision": -1.0}
    t_train = time.perf_counter()
    stopped = "epochs"
    for epoch in range(config.epochs):
        model.train()
        for module in frozen:  # frozen means frozen: their batch-norm statistics too
            module.eval()
        order = rng.permutation(train_eps)
        total = 0.0
        for i in range(0, len(order), config.batch_episodes):
            steps, target = batch_of(data, order[i:i + config.batch_episodes], features)
            loss, _ = losses(model, steps, target)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(order[i:i + config.batch_episodes])
        val = score(model, data, val_eps, features)
        row = {"epoch": epoch + 1, "train_loss": total / len(order), "seconds": time.perf_counter() - t_train,
               **{f"val_{k}": v for k, v in val.items()}}
        history.append(row)
        if progress:
            print(json.dumps(row), flush=True)
        if val["decision"] > best["decision"]:
            best = {"decision": val["decision"], "epoch": epoch + 1, "val": val,
                    "state": {k: v.detach().clone() for k, v in model.state_dict().items()}}
        if config.time_limit_min is not None and time.perf_counter() - t_train > 60 * config.time_limit_min:
            stopped = "time_limit"
            break
    model.load_state_dict(best["state"])
    metadata = {
        "train_config": {**asdict(config), "backbone": Path(config.backbone).name if config.backbone else None},
        "demo_config": data.config.to_dict(),
        "train_episodes": len(train_eps), "val_episodes": len(val_eps),
        "train_decisions": int(data.length[train_eps].sum()), "val_decisions": int(data.length[val_eps].sum()),
        "oracle_success": float(data.success.mean()), "best_epoch": best["epoch"], "val": best["val"],
        "epochs_run": len(history), "stopped": stopped, "features_seconds": features_s,
        "train_seconds": time.perf_counter() - t_train, "total_seconds": time.perf_counter() - t_start,
        "history": history,
    }
    save_e2e_checkpoint(out, model, metadata)
    return metadata


# ---------------------------------------------------------------------- checkpoints
def save_e2e_checkpoint(path: str | Path, model: E2ENet, metadata: dict[str, Any]) -> Path:
    """Write plain tensors and dicts (fp16 weights, loadable with ``weights_only=True``),
    atomically and within the shipping limit."""
    return write_checkpoint(path, {"format": FORMAT, "version": VERSION, "model_config": model.config.to_dict(),
                                   "state_dict": half_weights(model), "metadata": metadata})


def load_e2e_checkpoint(path: str | Path) -> tuple[E2ENet, dict[str, Any]]:
    """The network (fp32, eval mode) and metadata of a file written by
    :func:`save_e2e_checkpoint`; anything else raises one :class:`CheckpointError`."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"no end-to-end checkpoint at {path}")
    data = read_checkpoint(path, FORMAT, VERSION, ("model_config", "state_dict", "metadata"))
    try:
        config = E2EConfig.from_dict(dict(data["model_config"]))
        metadata = dict(data["metadata"])
    except (TypeError, ValueError, KeyError) as e:
        raise CheckpointError(f"{path} has invalid settings: {e}") from None
    model = E2ENet(config)
    load_weights(model, data["state_dict"], path)
    return model.eval(), metadata
