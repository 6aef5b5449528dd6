"""The learned translator's settings: network, loss and training run, with the presets.

Frozen dataclasses without torch, so ``nesy-maniskill train --help`` and the checks of
its options need not import it; the code that reads them is in :mod:`.model`,
:mod:`.losses` and :mod:`.training`.

Two presets:

* ``paper``: 224 px input, 50 epochs, lr 1e-4 halved at epochs 30 and 40, full-width
  attention (``attn_dim`` 512, 28 MB fp16 checkpoint): for a GPU.
* ``cpu``: what a 2-core machine finishes in about an hour on ~2,000 scenes: 128 px
  input with the backbone's last stage dilated (an 8 x 8 feature map; 4 x 4 would
  leave a few cells per object), 10 epochs, a 3x higher learning rate (3e-4, halved at
  60 % and 80 % of the epochs: a dozen epochs at 1e-4 barely move a network trained
  from scratch) and ``attn_dim`` 64, which keeps the fp16 checkpoint at 24.5 MB.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any


@dataclass(frozen=True)
class ModelConfig:
    """Architecture settings (see :mod:`.model`'s docstring for why two of them vary)."""

    num_queries: int = 10
    num_heads: int = 8
    attn_dim: int = 512
    output_stride: int = 32
    gnn_hidden: int = 256
    gnn_layers: int = 2
    det_hidden: int = 256
    cls_hidden: int = 64

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{f.name} must be an integer >= 1, got {v!r}")
        if self.output_stride not in (16, 32):
            raise ValueError(f"output_stride must be 16 or 32, got {self.output_stride}")
        if self.attn_dim % self.num_heads:
            raise ValueError(
                f"attn_dim ({self.attn_dim}) must be divisible by num_heads ({self.num_heads})"
            )

    def to_dict(self) -> dict[str, int]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ModelConfig:
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown model setting(s) {unknown}; valid: {sorted(valid)}")
        return cls(**data)


@dataclass(frozen=True)
class LossConfig:
    rel_weight: float = 2.0
    gamma: float = 2.0
    alpha: float = 1.0
    on_weight: float = 2.0
    small_scene_weight: float = 2.0
    small_scene_max_objects: int = 4

    def __post_init__(self) -> None:
        for name in ("rel_weight", "gamma", "alpha", "on_weight", "small_scene_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        m = self.small_scene_max_objects
        if isinstance(m, bool) or not isinstance(m, int) or m < 0:
            raise ValueError(f"small_scene_max_objects must be an integer >= 0, got {m!r}")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that shapes a training run (``max_train_scenes`` 0: the whole split;
    ``time_limit_min`` 0: none, else training stops after the epoch that passes it)."""

    image_size: int = 224
    epochs: int = 50
    batch_size: int = 32
    lr: float = 1e-4
    lr_milestones: tuple[int, ...] = (30, 40)
    lr_gamma: float = 0.5
    patience: int = 10
    max_train_scenes: int = 0
    seed: int = 0
    time_limit_min: float = 0.0
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        for name in ("image_size", "epochs", "batch_size", "patience"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.image_size % 32:
            raise ValueError(f"image_size must be a multiple of 32, got {self.image_size}")
        for name in ("max_train_scenes", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if not self.lr > 0 or not 0 < self.lr_gamma <= 1 or not self.time_limit_min >= 0:
            raise ValueError(
                f"need lr > 0, 0 < lr_gamma <= 1, time_limit_min >= 0; got {self.lr}, "
                f"{self.lr_gamma}, {self.time_limit_min}"
            )
        milestones = tuple(int(m) for m in self.lr_milestones)
        if any(m < 1 for m in milestones) or list(milestones) != sorted(set(milestones)):
            raise ValueError(f"lr_milestones must be increasing epochs >= 1, got {self.lr_milestones}")
        object.__setattr__(self, "lr_milestones", milestones)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lr_milestones"] = list(self.lr_milestones)
        return d


PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "cpu": TrainConfig(
        image_size=128, epochs=10, lr=3e-4, lr_milestones=(6, 8),
        model=ModelConfig(attn_dim=64, output_stride=16),
    ),
}


def scaled_milestones(epochs: int) -> tuple[int, ...]:
    """The paper's milestones (30, 40 of 50 epochs) at the same shares of ``epochs``."""
    ms = sorted({max(1, round(0.6 * epochs)), max(1, round(0.8 * epochs))})
    return tuple(m for m in ms if m < epochs) or (max(1, epochs - 1),)
