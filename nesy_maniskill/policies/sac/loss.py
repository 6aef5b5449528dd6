"""Discrete Soft Actor-Critic losses (Christodoulou 2019, "Soft Actor-Critic for Discrete
Action Settings", arXiv:1910.07207), with invalid actions masked.

With a categorical policy over a finite table, every expectation over actions is an exact
sum, so there is no reparameterisation (the paper's section 4):

- critic (eq. 3-4 with the soft value of eq. 10): for each Q head ``i``,
  ``(Q_i(s, a) - y)^2`` with ``y = r + gamma (1 - done) V(s')`` and
  ``V(s') = sum_a' pi(a'|s') [min_i Qtarget_i(s', a') - alpha log pi(a'|s')]``;
- actor (eq. 12): ``sum_a pi(a|s) [alpha log pi(a|s) - min_i Q_i(s, a)]``;
- temperature (eq. 11): ``log_alpha * (H(pi(.|s)) - H_target(s))``, gradient on
  ``log_alpha`` only (as torchrl's ``DiscreteSACLoss``: alpha is ``exp(log_alpha)``).

Each is averaged over the batch; the critic term is summed over the two heads. These are
the conventions of torchrl's ``DiscreteSACLoss`` with ``loss_function="l2"``, which the
tests use as an oracle where torchrl is installed (``tests/policies/sac/test_loss.py``).

Why not torchrl's loss itself: it has no action mask. With masked logits its
``prob * (alpha * log_prob - q)`` is ``0 * -inf = nan`` for every invalid action (and its
target entropy is one constant, ``0.98 log |A|``, whereas the number of valid actions here
ranges from 2 to ~40 of 122). Here masked actions contribute exactly 0 to every sum and
their Q values are never read; the target entropy is ``ratio * log(#valid actions)`` per
state (Christodoulou's ``0.98 log |A|`` is ``ratio = 0.98`` with everything valid).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

ActorFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""(obs, mask) -> masked logits (B, A), e.g. :class:`~.networks.Actor`."""
CriticFn = Callable[[torch.Tensor], torch.Tensor]
"""obs -> Q values of both heads (2, B, A), e.g. :class:`~.networks.TwinQ`."""


@dataclass(frozen=True)
class Batch:
    """Transitions as tensors: obs (B, F), mask (B, A) bool, action (B,) long, reward (B,),
    next_obs, next_mask, terminated (B,) float (1: no bootstrap)."""

    obs: torch.Tensor
    mask: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    next_mask: torch.Tensor
    terminated: torch.Tensor


@dataclass(frozen=True)
class Losses:
    critic: torch.Tensor
    actor: torch.Tensor
    alpha: torch.Tensor
    entropy: torch.Tensor  # mean policy entropy (detached)


def policy_terms(logits: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(pi, log_pi)`` with ``log_pi`` set to 0 where masked, so ``pi * log_pi`` is 0 there."""
    log_pi = torch.log_softmax(logits, dim=-1)
    return log_pi.exp(), torch.where(mask, log_pi, torch.zeros_like(log_pi))


def target_entropy(mask: torch.Tensor, ratio: float) -> torch.Tensor:
    """Per state: ``ratio`` of the largest entropy its valid actions allow."""
    return ratio * torch.log(mask.sum(-1).clamp(min=1).to(torch.float32))


def sac_losses(batch: Batch, actor: ActorFn, critic: CriticFn, target_critic: CriticFn,
               log_alpha: torch.Tensor, gamma: float, entropy_ratio: float) -> Losses:
    """The three losses of one batch (module doc); backpropagate each into its own parameters."""
    alpha = log_alpha.exp().detach()
    zero = torch.zeros((), dtype=torch.float32)
    with torch.no_grad():
        pi2, log_pi2 = policy_terms(actor(batch.next_obs, batch.next_mask), batch.next_mask)
        q2 = target_critic(batch.next_obs).min(0).values
        v2 = torch.where(batch.next_mask, pi2 * (q2 - alpha * log_pi2), zero).sum(-1)
        y = batch.reward + gamma * (1.0 - batch.terminated) * v2
    q = critic(batch.obs)
    q_a = q.gather(2, batch.action.view(1, -1, 1).expand(2, -1, 1)).squeeze(-1)
    critic_loss = ((q_a - y) ** 2).sum(0).mean()

    pi, log_pi = policy_terms(actor(batch.obs, batch.mask), batch.mask)
    q_min = q.detach().min(0).values
    actor_loss = torch.where(batch.mask, pi * (alpha * log_pi - q_min), zero).sum(-1).mean()
    entropy = -(pi * log_pi).sum(-1).detach()
    alpha_loss = (log_alpha * (entropy - target_entropy(batch.mask, entropy_ratio))).mean()
    return Losses(critic_loss, actor_loss, alpha_loss, entropy.mean())
