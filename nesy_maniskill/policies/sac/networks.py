"""The SAC agent's networks: a categorical policy and twin Q heads over the fixed action table.

Both are plain MLPs on the flattened belief (:mod:`.features`): the observation is a
fixed-size vector, so nothing set- or graph-shaped is needed. Discrete SAC's Q network
outputs one value per action (Christodoulou 2019, section 4), so the soft state value is an
exact sum over the table instead of a sampled estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from nesy_maniskill.policies.sac.features import FEATURE_SIZE, NUM_ACTIONS


@dataclass(frozen=True)
class NetConfig:
    hidden: tuple[int, ...] = (128, 128)

    def __post_init__(self) -> None:
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden sizes must be positive, got {self.hidden}")


def mlp(hidden: tuple[int, ...], n_in: int = FEATURE_SIZE, n_out: int = NUM_ACTIONS) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Logits over the action table; invalid actions are masked to -inf."""

    def __init__(self, config: NetConfig = NetConfig()) -> None:
        super().__init__()
        self.net = mlp(config.hidden)

    def forward(self, obs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.net(obs).masked_fill(~mask, float("-inf"))


class TwinQ(nn.Module):
    """Two independent Q heads (clipped double-Q, Fujimoto et al. 2018, as SAC uses): (2, B, A)."""

    def __init__(self, config: NetConfig = NetConfig()) -> None:
        super().__init__()
        self.q1, self.q2 = mlp(config.hidden), mlp(config.hidden)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([self.q1(obs), self.q2(obs)])
