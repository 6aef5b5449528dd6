"""Training discrete SAC on the model environment: replay, updates, the curve, the checkpoint.

One iteration steps all ``envs`` model episodes once with actions sampled from the
policy (uniform over valid actions for the first ``random_steps``), stores the
transitions in a ring buffer, and makes ``updates_per_iter`` gradient steps on uniform
minibatches (critic, actor, temperature; targets follow by Polyak averaging, as in
Haarnoja et al. 2018 and Christodoulou 2019). Rewards are scaled by ``reward_scale`` for
the networks (Q values of order 10 rather than 100 keep the entropy temperature and the
critic's step size in a workable range); the curve reports unscaled returns.

Every ``log_every`` model steps the curve records the mean return and the model success
(the share of episodes ended in that window that stopped with the goal holding), per
task family too. The run ends after ``total_steps`` model steps or ``time_limit_min``
minutes, whichever comes first; then the deterministic (argmax) policy is evaluated on
fresh model episodes per family.

The checkpoint is a dict of plain tensors, numbers and strings (``torch.load(...,
weights_only=True)`` reads it): the actor's weights (the deployed policy needs nothing
else), the configs, and the metadata (steps, seconds, curve, evaluation).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from nesy_maniskill.learning.checkpoint import (
    CheckpointError,
    load_weights,
    read_checkpoint,
    write_checkpoint,
)
from nesy_maniskill.policies.pomdp.stacking_world import StackingModelConfig
from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.policies.sac.loss import Batch, sac_losses
from nesy_maniskill.policies.sac.model_env import ModelEnv, ModelEnvConfig
from nesy_maniskill.policies.sac.networks import Actor, NetConfig, TwinQ

KIND = "nesy_maniskill.sac"
VERSION = 1


@dataclass(frozen=True)
class SACConfig:
    """The learner's settings (``nesy-maniskill train --model sac`` options override them)."""

    envs: int = 32
    total_steps: int = 5_000_000
    time_limit_min: float | None = 40.0
    random_steps: int = 20_000
    buffer: int = 200_000
    batch_size: int = 128
    updates_per_iter: int = 1
    gamma: float = 0.95
    tau: float = 0.005
    lr: float = 3e-4
    alpha_init: float = 0.2
    entropy_ratio: float = 0.3
    reward_scale: float = 0.1
    log_every: int = 10_000
    eval_episodes: int = 500
    seed: int = 0
    net: NetConfig = field(default_factory=NetConfig)
    env: ModelEnvConfig = field(default_factory=ModelEnvConfig)

    def __post_init__(self) -> None:
        for name in ("envs", "total_steps", "buffer", "batch_size", "updates_per_iter", "log_every",
                     "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0 < self.gamma < 1 or not 0 < self.tau <= 1:
            raise ValueError(f"need 0 < gamma < 1 and 0 < tau <= 1, got {self.gamma}, {self.tau}")
        if self.lr <= 0 or self.alpha_init <= 0 or self.reward_scale <= 0:
            raise ValueError("lr, alpha_init and reward_scale must be positive")
        if not 0 <= self.entropy_ratio < 1:
            raise ValueError(f"entropy_ratio must lie in [0, 1), got {self.entropy_ratio}")


class Replay:
    """A ring buffer of transitions; observations kept as float16 (probabilities need no more)."""

    def __init__(self, capacity: int, rng: np.random.Generator) -> None:
        self.cap, self.rng, self.n, self.i = capacity, rng, 0, 0
        self.obs = np.zeros((capacity, F.FEATURE_SIZE), dtype=np.float16)
        self.next_obs = np.zeros_like(self.obs)
        self.mask = np.zeros((capacity, F.NUM_ACTIONS), dtype=bool)
        self.next_mask = np.zeros_like(self.mask)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)

    def add(self, obs, mask, action, reward, next_obs, next_mask, terminated) -> None:
        k = len(action)
        idx = (self.i + np.arange(k)) % self.cap
        for arr, v in ((self.obs, obs), (self.mask, mask), (self.action, action), (self.reward, reward),
                       (self.next_obs, next_obs), (self.next_mask, next_mask), (self.terminated, terminated)):
            arr[idx] = v
        self.i = (self.i + k) % self.cap
        self.n = min(self.n + k, self.cap)

    def sample(self, size: int) -> Batch:
        j = self.rng.integers(0, self.n, size)
        t = torch.from_numpy
        return Batch(t(self.obs[j].astype(np.float32)), t(self.mask[j]), t(self.action[j]),
                     t(self.reward[j]), t(self.next_obs[j].astype(np.float32)), t(self.next_mask[j]),
                     t(self.terminated[j]))


class Learner:
    """The networks, optimisers and one gradient step (kept apart from the loop for tests)."""

    def __init__(self, config: SACConfig) -> None:
        torch.manual_seed(config.seed)
        self.cfg = config
        self.actor, self.critic, self.target = Actor(config.net), TwinQ(config.net), TwinQ(config.net)
        self.target.load_state_dict(self.critic.state_dict())
        self.target.requires_grad_(False)
        self.log_alpha = torch.tensor(float(np.log(config.alpha_init)), requires_grad=True)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=config.lr)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=config.lr)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=config.lr)

    def update(self, batch: Batch) -> dict[str, float]:
        c = self.cfg
        losses = sac_losses(batch, self.actor, self.critic, self.target, self.log_alpha, c.gamma,
                            c.entropy_ratio)
        for opt, loss in ((self.opt_critic, losses.critic), (self.opt_actor, losses.actor),
                          (self.opt_alpha, losses.alpha)):
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        with torch.no_grad():
            for p, tp in zip(self.critic.parameters(), self.target.parameters(), strict=True):
                tp.lerp_(p, c.tau)
        return {"critic": float(losses.critic.detach()), "actor": float(losses.actor.detach()),
                "alpha": float(self.log_alpha.detach().exp()), "entropy": float(losses.entropy)}

    @torch.no_grad()
    def act(self, obs: np.ndarray, mask: np.ndarray, greedy: bool = False) -> np.ndarray:
        logits = self.actor(torch.from_numpy(obs), torch.from_numpy(mask))
        if greedy:
            return logits.argmax(-1).numpy()
        return torch.distributions.Categorical(logits=logits).sample().numpy()


def _random_valid(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniform over each row's valid actions (stop kept out: a random stop ends nothing useful)."""
    m = mask.copy()
    m[:, F.STOP] &= ~m[:, :F.STOP].any(axis=1)
    g = rng.random(m.shape) * m
    return g.argmax(axis=1)


def evaluate(learner: Learner, env_config: ModelEnvConfig, episodes: int, seed: int) -> dict[str, Any]:
    """Greedy policy on ``episodes`` fresh model episodes per family (one per parallel env, so
    long episodes count as often as short ones): success and mean return."""
    out: dict[str, Any] = {}
    for fam in env_config.families:
        env = ModelEnv(episodes, dataclasses.replace(env_config, families=(fam,)), seed)
        ret, live = np.zeros(episodes), np.ones(episodes, dtype=bool)
        success = np.zeros(episodes, dtype=bool)
        while live.any():
            obs, mask, _ = env.observe()
            st = env.step(learner.act(obs, mask, greedy=True))
            ret += st.reward * live
            ended = live & (st.terminated | st.truncated)
            success |= ended & st.success
            live &= ~ended
            env.reset_ended(st.terminated | st.truncated)
        out[fam] = {"success": float(success.mean()), "return": float(ret.mean()), "episodes": episodes}
    return out


def train(config: SACConfig, progress: bool = True) -> tuple[Learner, dict[str, Any]]:
    """Run SAC on the model environment (module doc); returns the learner and the metadata."""
    c = config
    rng = np.random.default_rng(c.seed)
    env = ModelEnv(c.envs, c.env, c.seed)
    learner, replay = Learner(c), Replay(c.buffer, rng)
    families = c.env.families
    curve: list[dict[str, Any]] = []
    ret = np.zeros(c.envs)
    window: dict[str, list] = {"ret": [], "succ": [], "fam": [], "stats": []}
    obs, mask, _ = env.observe()
    steps, t0 = 0, time.perf_counter()
    stopped = "steps"
    while steps < c.total_steps:
        if c.time_limit_min is not None and time.perf_counter() - t0 > 60 * c.time_limit_min:
            stopped = "time"
            break
        action = _random_valid(mask, rng) if steps < c.random_steps else learner.act(obs, mask)
        st = env.step(action)
        ended = st.terminated | st.truncated
        # a truncated episode bootstraps from its last observation; a terminated one from nothing
        replay.add(obs, mask, action, st.reward * c.reward_scale, st.obs, st.mask,
                   st.terminated.astype(np.float32))
        env.reset_ended(ended)
        next_obs, next_mask, _ = env.observe()
        ret += st.reward
        for i in np.nonzero(ended)[0]:
            window["ret"].append(ret[i])
            window["succ"].append(bool(st.success[i]))
            window["fam"].append(int(st.family[i]))
            ret[i] = 0.0
        obs, mask = next_obs, next_mask
        steps += c.envs
        if replay.n >= c.batch_size and steps >= c.random_steps:
            for _ in range(c.updates_per_iter):
                window["stats"].append(learner.update(replay.sample(c.batch_size)))
        if steps // c.log_every != (steps - c.envs) // c.log_every:
            curve.append(_log_point(steps, time.perf_counter() - t0, window, families))
            window = {"ret": [], "succ": [], "fam": [], "stats": []}
            if progress:
                p = curve[-1]
                print(f"{p['steps']:>9d} steps {p['seconds']:7.0f} s  return {p['return']:7.2f}  "
                      f"success {p['success']:.3f}  alpha {p.get('alpha', float('nan')):.4f}  "
                      f"entropy {p.get('entropy', float('nan')):.3f}", flush=True)
    seconds = time.perf_counter() - t0
    meta = {"steps": steps, "seconds": seconds, "stopped": stopped, "curve": curve,
            "eval": evaluate(learner, c.env, c.eval_episodes, c.seed + 1),
            "updates": int(max(0, steps - max(c.random_steps, c.batch_size)) // c.envs * c.updates_per_iter)}
    return learner, meta


def _log_point(steps: int, seconds: float, w: dict[str, list], families: tuple[str, ...]) -> dict[str, Any]:
    p: dict[str, Any] = {"steps": steps, "seconds": round(seconds, 1), "episodes": len(w["ret"]),
                         "return": float(np.mean(w["ret"])) if w["ret"] else float("nan"),
                         "success": float(np.mean(w["succ"])) if w["succ"] else float("nan")}
    fam, succ = np.array(w["fam"], dtype=np.int64), np.array(w["succ"], dtype=bool)
    p["success_by_family"] = {f: float(succ[fam == k].mean()) if (fam == k).any() else float("nan")
                              for k, f in enumerate(families)}
    if w["stats"]:
        for key in w["stats"][0]:
            p[key] = float(np.mean([s[key] for s in w["stats"]]))
    return p


# ---------------------------------------------------------------------- checkpoint
def _config_dict(config: SACConfig) -> dict[str, Any]:
    d = dataclasses.asdict(config)
    d["net"]["hidden"] = list(config.net.hidden)
    d["env"]["families"] = list(config.env.families)
    return d


def config_from_dict(d: dict[str, Any]) -> SACConfig:
    env = dict(d["env"])
    env["model"] = StackingModelConfig(**env["model"])
    env["families"] = tuple(env["families"])
    return SACConfig(**{**d, "net": NetConfig(tuple(d["net"]["hidden"])), "env": ModelEnvConfig(**env)})


def save_checkpoint(path: str | Path, learner: Learner, meta: dict[str, Any]) -> None:
    """Write the actor, the config and the metadata (module doc), atomically; JSON-safe
    metadata only."""
    write_checkpoint(path, {"format": KIND, "version": VERSION, "features": F.FEATURE_SIZE, "actions": F.NUM_ACTIONS,
                            "actor": {k: v.detach().clone() for k, v in learner.actor.state_dict().items()},
                            "config": _config_dict(learner.cfg), "metadata": meta})


def load_checkpoint(path: str | Path) -> tuple[Actor, SACConfig, dict[str, Any]]:
    """The actor (eval mode), config and metadata of a SAC checkpoint; a missing file raises
    ``FileNotFoundError``, a corrupted or foreign one :class:`CheckpointError` naming the problem."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"SAC checkpoint {path} does not exist")
    ck = read_checkpoint(path, KIND, VERSION, ("features", "actions", "actor", "config", "metadata"))
    if ck["features"] != F.FEATURE_SIZE or ck["actions"] != F.NUM_ACTIONS:
        raise CheckpointError(f"SAC checkpoint {path} was made for {ck['features']} features / {ck['actions']} "
                              f"actions, this code has {F.FEATURE_SIZE} / {F.NUM_ACTIONS}")
    try:
        config = config_from_dict(ck["config"])
    except (TypeError, ValueError, KeyError) as e:
        raise CheckpointError(f"{path} has invalid settings: {e}") from None
    actor = Actor(config.net)
    load_weights(actor, ck["actor"], path)
    return actor.eval(), config, dict(ck["metadata"])
