"""Shared parts of the learned baselines' networks: input standardisation and MLPs.

The feature scales differ by orders of magnitude (metres, histogram shares, one-hots),
so both models standardise their raw inputs with the training split's mean and std,
kept as buffers in the model (and so in the checkpoint): the translator feeds raw
features exactly as :mod:`.features` computes them, at training and at run time.
"""

from __future__ import annotations

import torch
from torch import nn

from nesy_maniskill.perception.baselines.features import N_OBJECT, N_PAIR, pair_geometry


def mlp(n_in: int, hidden: int, n_out: int, layers: int = 2) -> nn.Sequential:
    """``layers`` hidden ReLU layers of width ``hidden``, then a linear output."""
    mods: list[nn.Module] = []
    for k in range(layers):
        mods += [nn.Linear(n_in if k == 0 else hidden, hidden), nn.ReLU()]
    return nn.Sequential(*mods, nn.Linear(hidden, n_out))


class Standardiser(nn.Module):
    """``(x - mean) / std`` for object rows (N_OBJECT) and pair geometry (N_PAIR)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("obj_mean", torch.zeros(N_OBJECT))
        self.register_buffer("obj_std", torch.ones(N_OBJECT))
        self.register_buffer("pair_mean", torch.zeros(N_PAIR))
        self.register_buffer("pair_std", torch.ones(N_PAIR))

    @torch.no_grad()
    def fit(self, features: torch.Tensor, seen: torch.Tensor) -> None:
        """Fit on the seen objects of scenes (features (K, M, N_OBJECT), seen (K, M)) and
        the ordered pairs of distinct seen objects within each scene."""
        objects = features[seen]
        if objects.shape[0] < 2:
            raise ValueError(f"need at least 2 seen objects to standardise, got {objects.shape[0]}")
        self.obj_mean.copy_(objects.mean(0))
        self.obj_std.copy_(objects.std(0).clamp_min(1e-3))
        m = seen.shape[1]
        both = seen[:, :, None] & seen[:, None, :] & ~torch.eye(m, dtype=torch.bool, device=seen.device)
        pairs = pair_geometry(features[:, :, None], features[:, None, :])[both]
        if pairs.shape[0] >= 2:
            self.pair_mean.copy_(pairs.mean(0))
            self.pair_std.copy_(pairs.std(0).clamp_min(1e-3))

    def objects(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.obj_mean) / self.obj_std

    def pairs(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """The pair input of ``a`` over ``b`` (raw rows, broadcastable): both objects
        standardised and their standardised relative geometry."""
        a, b = torch.broadcast_tensors(a, b)
        geo = (pair_geometry(a, b) - self.pair_mean) / self.pair_std
        return torch.cat([self.objects(a), self.objects(b), geo], dim=-1)


PAIR_INPUT = 2 * N_OBJECT + N_PAIR
