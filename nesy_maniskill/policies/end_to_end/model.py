"""The ``end-to-end`` network: ResNet-18 per image, an LSTM over the episode, three heads.

The seed paper's neural end-to-end baseline is "ResNet + LSTM imitation": a CNN embeds
each observation, a recurrent network carries the episode's history, and the next
skill call is read off its state, trained by behaviour cloning. Ours, step by step:

* the scene camera's RGB (``image_size`` px) through the project's own ResNet-18
  (:class:`~nesy_maniskill.learning.resnet.ResNet18`, ImageNet-style
  normalisation, no torchvision); its last map (512 x 4 x 4 at 128 px) reduced per cell
  by a 1x1 convolution to :data:`REDUCED` channels, flattened and projected to ``embed``;
* the previous call as the runner reports it (kind, object, target, success; "none"
  at the first step) and the goal (each On / Clear atom as relation + identities,
  summed) and the episode's catalogue (the identities the robot is told it will meet,
  summed), all through one shared identity embedding;
* their concatenation -> ReLU layer -> LSTM (``hidden``);
* heads: action kind (pick / place / stop); object (one logit per catalogue identity);
  target (per identity, and the table). Object and target are masked to the episode's
  identities (and the table), so the network can only name objects of this episode;
  the caller maps identities back to the episode's object names.

Objects are named by catalogue identity, not by slot (``o0``, ``o1`` are arbitrary
per episode), so what is learned about an object's looks carries across episodes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from torch import nn

from nesy_maniskill.learning.resnet import FEATURE_DIM, IMAGE_MEAN, IMAGE_STD, ResNet18
from nesy_maniskill.policies.end_to_end.demos import GOAL_RELATIONS, KINDS, MODEL_IDS, TABLE_ID

NUM_IDS = len(MODEL_IDS)
NUM_TARGETS = NUM_IDS + 1  # the identities, then the table
REDUCED = 32
"""Channels of layer4's map kept per cell (a 1x1 convolution): the embedding keeps
*where* things are, which global average pooling would throw away."""


@dataclass(frozen=True)
class E2EConfig:
    """The architecture (stored in the checkpoint, so a file rebuilds its own network)."""

    image_size: int = 128
    embed: int = 256
    hidden: int = 256
    id_dim: int = 32

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{f.name} must be an integer >= 1, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> E2EConfig:
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown end-to-end settings {unknown}; valid: {sorted(valid)}")
        return cls(**data)


@dataclass(frozen=True, eq=False)
class Steps:
    """A batch of episodes, padded to T steps: (B, T, ...) per-step inputs, (B, ...) per episode.

    ``previous`` (B, T, 4): kind, object, target, success of the previous call (-1: none);
    ``goal`` (B, G, 3): relation, identity, identity (-1: none); ``models`` (B, M): the
    episode's identities (-1: padding); ``valid`` (B, T) bool. ``images`` is either
    (B, T, 3, H, W) uint8 pixels or (B, T, C, h, w) trunk features (training caches them).
    """

    images: torch.Tensor
    previous: torch.Tensor
    goal: torch.Tensor
    models: torch.Tensor
    valid: torch.Tensor


def _shift(codes: torch.Tensor) -> torch.Tensor:
    """Codes with -1 ("none") as the last embedding row."""
    return torch.where(codes < 0, torch.full_like(codes, NUM_TARGETS), codes).long()


class E2ENet(nn.Module):
    """ResNet-18 + LSTM imitation policy network (see module docstring)."""

    def __init__(self, config: E2EConfig = E2EConfig()) -> None:
        super().__init__()
        self.config = config
        self.encoder = ResNet18(output_stride=32)
        self.register_buffer("mean", torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGE_STD).view(1, 3, 1, 1), persistent=False)
        d = config.id_dim
        cells = (config.image_size // 32) ** 2  # layer4's map: 4 x 4 at 128 px
        self.image_reduce = nn.Sequential(nn.Conv2d(FEATURE_DIM, REDUCED, 1), nn.ReLU())
        self.image_proj = nn.Linear(REDUCED * cells, config.embed)
        self.identity = nn.Embedding(NUM_TARGETS + 1, d)  # identities, table, none
        self.kind = nn.Embedding(len(KINDS) + 1, d)
        self.success = nn.Embedding(3, d)
        self.relation = nn.Embedding(len(GOAL_RELATIONS) + 1, d)
        self.goal_atom = nn.Sequential(nn.Linear(3 * d, config.embed), nn.ReLU(), nn.Linear(config.embed, config.embed))
        self.step = nn.Sequential(nn.Linear(2 * config.embed + 5 * d, config.embed), nn.ReLU())
        self.lstm = nn.LSTM(config.embed, config.hidden, batch_first=True)
        self.kind_head = nn.Linear(config.hidden, len(KINDS))
        self.object_head = nn.Linear(config.hidden, NUM_IDS)
        self.target_head = nn.Linear(config.hidden + d, NUM_TARGETS)

    # ------------------------------------------------------------------ image part
    def trunk(self, images: torch.Tensor) -> torch.Tensor:
        """Stem to layer3 of the ResNet on (N, 3, H, W) uint8 images: (N, 256, H/16, W/16)."""
        x = (images.float() / 255.0 - self.mean) / self.std
        e = self.encoder
        return e.layer3(e.layer2(e.layer1(e.stem(x))))

    def embed_images(self, x: torch.Tensor) -> torch.Tensor:
        """(N, embed) image embeddings of uint8 pixels (N, 3, H, W), or of cached
        features: the trunk's (N, 256, h, w) or layer4's (N, 512, h', w')."""
        if x.dtype == torch.uint8:
            x = self.trunk(x)
        x = x.float()
        if x.shape[1] != FEATURE_DIM:
            x = self.encoder.layer4(x)
        return self.image_proj(torch.flatten(self.image_reduce(x), 1))

    # ------------------------------------------------------------------ sequence part
    def forward(
        self, steps: Steps, state: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> tuple[dict[str, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
        """Masked logits ``kind`` (B, T, 3), ``object`` (B, T, NUM_IDS), ``target``
        (B, T, NUM_TARGETS) (teacher-forced on the demonstrated object), and the LSTM state."""
        b, t = steps.valid.shape
        flat = steps.images.reshape(b * t, *steps.images.shape[2:])
        img = self.embed_images(flat).reshape(b, t, -1)
        prev = steps.previous
        success = torch.where(prev[..., 3] < 0, torch.full_like(prev[..., 3], 2), prev[..., 3]).long()
        kind = torch.where(prev[..., 0] < 0, torch.full_like(prev[..., 0], len(KINDS)), prev[..., 0]).long()
        prev_emb = torch.cat([self.kind(kind), self.identity(_shift(prev[..., 1])),
                              self.identity(_shift(prev[..., 2])), self.success(success)], dim=-1)
        goal = steps.goal
        rel = torch.where(goal[..., 0] < 0, torch.full_like(goal[..., 0], len(GOAL_RELATIONS)), goal[..., 0]).long()
        atoms = self.goal_atom(torch.cat([self.relation(rel), self.identity(_shift(goal[..., 1])),
                                          self.identity(_shift(goal[..., 2]))], dim=-1))
        goal_vec = (atoms * (goal[..., 0] >= 0).unsqueeze(-1)).sum(dim=1)  # (B, embed)
        present = steps.models >= 0
        catalogue = (self.identity(_shift(steps.models)) * present.unsqueeze(-1)).sum(dim=1)  # (B, d)
        x = self.step(torch.cat([img, prev_emb, goal_vec.unsqueeze(1).expand(b, t, -1),
                                 catalogue.unsqueeze(1).expand(b, t, -1)], dim=-1))
        h, state = self.lstm(x, state)
        mask = self.identity_mask(steps.models)  # (B, NUM_TARGETS)
        return {"kind": self.kind_head(h), "object": self._masked(self.object_head(h), mask[:, :NUM_IDS]),
                "h": h, "mask": mask}, state

    def target_logits(self, h: torch.Tensor, obj: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Target logits (B, T, NUM_TARGETS) given the object being placed (B, T) (-1: none):
        masked to the episode's identities and the table, the object itself excluded."""
        logits = self.target_head(torch.cat([h, self.identity(_shift(obj))], dim=-1))
        own = nn.functional.one_hot(obj.clamp(min=0).long(), NUM_TARGETS).bool() & (obj >= 0).unsqueeze(-1)
        return self._masked(logits, mask.unsqueeze(1) & ~own)

    @staticmethod
    def identity_mask(models: torch.Tensor) -> torch.Tensor:
        """(B, NUM_TARGETS) bool: the episode's identities, and the table."""
        mask = torch.zeros(models.shape[0], NUM_TARGETS, dtype=torch.bool, device=models.device)
        rows, cols = torch.nonzero(models >= 0, as_tuple=True)
        mask[rows, models[rows, cols].long()] = True
        mask[:, TABLE_ID] = True
        return mask

    @staticmethod
    def _masked(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if mask.dim() == 2:
            mask = mask.unsqueeze(1)
        return logits.masked_fill(~mask, torch.finfo(logits.dtype).min)


def init_encoder_from(model: E2ENet, state: dict[str, torch.Tensor], prefix: str = "net.backbone.") -> int:
    """Copy a ResNet-18's weights (``prefix`` + name, e.g. the shipped ``learned-rgbd``
    checkpoint's backbone) into the encoder; returns how many tensors were copied."""
    own = model.encoder.state_dict()
    picked = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
    missing = sorted(set(own) - set(picked))
    if missing:
        raise ValueError(f"the backbone weights lack {missing[:5]} (prefix {prefix!r})")
    model.encoder.load_state_dict({k: picked[k].to(own[k].dtype) for k in own})
    return len(own)
