"""The ``oracle`` and ``noisy`` translators: the simulator's truth, exact or through noise.

Both READ THE SIMULATOR (``reads_simulator = True``, hence ``privileged = True``): they
need frames built with the env and are upper bounds or controlled baselines, never
perception.

The noise model of ``noisy`` (:class:`NoiseConfig`) has three sources, applied to the
logit of every atom (true atoms start at ``+confidence``, false ones at ``-confidence``):

1. model bias: each atom of relation r is flipped to the wrong sign with probability
   ``flip_prob[r]``. Flips are *systematic*: drawn from ``bias_seed`` and the episode's
   scene layout, so every look at the same episode repeats them (fusing looks cannot
   average a biased model's mistakes away);
2. sensor noise: Gaussian noise of std ``logit_std`` on the logit, fresh per look.
   With ``logit_std**2 == 2 * confidence`` the logit is exactly the log-odds of the
   noisy evidence for balanced classes, i.e. calibrated;
3. partial observability: the logit is scaled by ``1 - occlusion * (1 - v)``, with v
   the smallest visibility (segmentation pixels over the true silhouette) among the
   atom's objects, so atoms about hidden objects move toward 0.5.

Symmetric relations get one flip and one noise draw per unordered pair. Object
estimates are the true boxes with Gaussian position noise of ``position_std`` metres
per axis, and say so: their covariance is that noise's (the yaw stays exact).
With ``confidence = inf`` and no noise, ``noisy`` returns exactly the oracle's belief.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from nesy_maniskill.perception.base import PerceptionFrame, Translator, require_env
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.perception.truth import true_estimates
from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
    diagonal_covariance,
)
from nesy_maniskill.symbolic.labels import truth_arrays


def _true_state(translator: Translator, frame: PerceptionFrame) -> tuple[object, SymbolicState]:
    env = require_env(translator, frame)
    truth = env.symbolic_state()
    if tuple(truth.objects) != frame.object_names:
        raise ValueError(
            f"frame objects {frame.object_names} differ from the env's {truth.objects}: "
            "the frame is from another episode"
        )
    return env, truth


@register_translator("oracle", description="true state as certainties (reads the simulator)")
class OracleTranslator(Translator):
    """The true state as certainties. READS THE SIMULATOR (an upper bound, not perception)."""

    reads_simulator = True

    def translate(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        env, truth = _true_state(self, frame)
        return ProbabilisticSymbolicState.from_state(truth, estimates=true_estimates(env, frame))


def _flip_tuple(flip_prob: float | Mapping) -> tuple[float, ...]:
    if isinstance(flip_prob, Mapping):
        probs = {rel: 0.0 for rel in RELATIONS}
        for key, value in flip_prob.items():
            rel = key if isinstance(key, Relation) else Relation.parse(str(key))
            probs[rel] = value
        values = [probs[rel] for rel in RELATIONS]
    elif isinstance(flip_prob, tuple | list) and len(flip_prob) == len(RELATIONS):
        values = list(flip_prob)
    else:
        values = [flip_prob] * len(RELATIONS)
    for rel, v in zip(RELATIONS, values, strict=True):
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
            raise ValueError(f"flip probability of {rel.value} must lie in [0, 1], got {v!r}")
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class NoiseConfig:
    """The noise model of the ``noisy`` translator (see the module docstring).

    ``flip_prob`` is one probability for every relation or a mapping of relation
    names to probabilities (others 0); it is stored as a tuple in ``RELATIONS`` order.
    ``seed`` seeds the per-look sensor and position noise.
    """

    confidence: float = 3.0
    logit_std: float = 1.5
    flip_prob: float | Mapping[str, float] | tuple[float, ...] = 0.01
    occlusion: float = 1.0
    position_std: float = 0.005
    seed: int | None = None
    bias_seed: int = 0

    def __post_init__(self) -> None:
        c = self.confidence
        if isinstance(c, bool) or not isinstance(c, int | float) or math.isnan(c) or c <= 0:
            raise ValueError(f"confidence must be a number > 0 (inf allowed), got {c!r}")
        for name in ("logit_std", "position_std"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v < 0
            ):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        o = self.occlusion
        if isinstance(o, bool) or not isinstance(o, int | float) or not 0.0 <= o <= 1.0:
            raise ValueError(f"occlusion must lie in [0, 1], got {o!r}")
        if math.isinf(c) and (self.logit_std > 0 or self.occlusion > 0):
            raise ValueError(
                "confidence=inf is certain evidence: it admits no logit noise and no "
                "occlusion scaling (set logit_std=0 and occlusion=0, or a finite confidence)"
            )
        for name in ("seed", "bias_seed"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        object.__setattr__(self, "flip_prob", _flip_tuple(self.flip_prob))

    @classmethod
    def none(cls) -> NoiseConfig:
        """No noise at all: the oracle's belief, exactly."""
        return cls(
            confidence=math.inf, logit_std=0.0, flip_prob=0.0, occlusion=0.0, position_std=0.0
        )

    def flip(self, rel: Relation) -> float:
        return self.flip_prob[RELATIONS.index(rel)]  # type: ignore[index]


def _scene_key(env: object) -> int:
    layout = getattr(env, "layout", None)
    return zlib.crc32(repr(layout).encode()) if layout is not None else 0


def _symmetric(a: np.ndarray) -> np.ndarray:
    upper = np.triu(a, 1)
    return upper + upper.T


@register_translator(
    "noisy", config=NoiseConfig, description="true state through a noise model (reads the simulator)"
)
class NoisyTranslator(Translator):
    """The true state through :class:`NoiseConfig`. READS THE SIMULATOR (a baseline)."""

    reads_simulator = True

    def __init__(self, config: NoiseConfig = NoiseConfig()) -> None:
        self.config = config
        self.rng = np.random.default_rng(config.seed)

    def reseed(self, seed: int) -> None:
        self.rng = derive_rng(*(s for s in (self.config.seed, seed) if s is not None))

    def translate(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        cfg = self.config
        env, truth = _true_state(self, frame)
        estimates = true_estimates(env, frame)
        n = len(frame.object_names)
        vis = np.array([estimates[o].visibility for o in frame.object_names])
        bias_rng = derive_rng(cfg.bias_seed, _scene_key(env))
        truths = truth_arrays(truth)
        probs: dict[Relation, np.ndarray] = {}
        for rel in RELATIONS:
            shape = (n,) if rel.arity == 1 else (n, n)
            sign = np.where(truths[rel], 1.0, -1.0)
            flips = bias_rng.random(shape) < cfg.flip(rel)  # drawn always: fixed per scene
            noise = self.rng.normal(0.0, 1.0, shape) * cfg.logit_std
            if rel.arity == 2:
                v = np.minimum(vis[:, None], vis[None, :])
                if rel.symmetric:
                    flips, noise = _symmetric(flips).astype(bool), _symmetric(noise)
            else:
                v = vis
            sign = np.where(flips, -sign, sign)
            z = (1.0 - cfg.occlusion * (1.0 - v)) * (sign * cfg.confidence + noise)
            p = 1.0 / (1.0 + np.exp(-z))
            if rel.arity == 2:
                np.fill_diagonal(p, 0.0)
            probs[rel] = p
        if cfg.position_std > 0:
            std = cfg.position_std
            estimates = {
                name: replace(
                    est,
                    position=tuple(
                        float(x) for x in np.asarray(est.position) + self.rng.normal(0.0, std, 3)
                    ),
                    covariance=diagonal_covariance(std, std, std, 0.0),
                )
                for name, est in estimates.items()
            }
        return ProbabilisticSymbolicState(frame.object_names, probs, estimates)
