"""Fusing a second look at the same objects into the current belief.

An information action (look closer, push an obstacle aside) yields a fresh belief
over the same objects. Treating looks as independent evidence, Bayes' rule in
log-odds is a sum:

    logit(posterior) = logit(prior belief) + logit(observation) - logit(base rate)

where the base rate (default 0.5, i.e. logit 0) is the probability the translator
would output with no information: subtracting it once stops the prior that every
look bakes in from being counted again with each look. Input probabilities are
clipped to ``[eps, 1 - eps]`` and the posterior logit to ``+-max_logit``, so no number
of looks makes an atom certain enough that later contrary evidence is ignored.

An atom is observed in the second look only if all its objects were: listed in the
observation and, where it has an estimate, seen (visibility above
``min_visibility``). Unobserved atoms keep the prior probability unchanged.

Object geometry fuses by precision (:func:`fuse_estimates`): two looks that state their
covariance are two Gaussians over (x, y, z, yaw), and their product weighs each by its
information, so a close wrist view's millimetres are not diluted by a far scene view's
centimetres. Yaw is compared modulo the box symmetry (a box turned by half a turn, or by
a quarter with its sides swapped, is the same box). Whether two such estimates describe
the same pose at all is their squared Mahalanobis distance (:func:`estimate_distance2`),
the gate a tracker tests before fusing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.symbolic.atoms import (
    EXACT_STD,
    RELATIONS,
    ObjectEstimate,
    ProbabilisticSymbolicState,
    wrap_angle,
)


@dataclass(frozen=True)
class FusionConfig:
    base_rate: float = 0.5
    eps: float = 1e-4
    max_logit: float = 9.0  # p within about 1.2e-4 of 0 or 1
    min_visibility: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.base_rate < 1.0:
            raise ValueError(f"base_rate must lie in (0, 1), got {self.base_rate}")
        if not 0.0 < self.eps < 0.5:
            raise ValueError(f"eps must lie in (0, 0.5), got {self.eps}")
        if not (np.isfinite(self.max_logit) and self.max_logit > 0):
            raise ValueError(f"max_logit must be finite and > 0, got {self.max_logit}")
        if not 0.0 <= self.min_visibility < 1.0:
            raise ValueError(f"min_visibility must lie in [0, 1), got {self.min_visibility}")


def _logit(p: np.ndarray, eps: float) -> np.ndarray:
    p = np.clip(p, eps, 1.0 - eps)
    return np.log(p) - np.log1p(-p)


def observed_objects(
    prior: ProbabilisticSymbolicState,
    observation: ProbabilisticSymbolicState,
    min_visibility: float = 0.0,
) -> np.ndarray:
    """Boolean (N,) over ``prior.objects``: which the observation actually saw."""
    unknown = sorted((set(observation.objects) | set(observation.estimates)) - set(prior.objects))
    if unknown:
        raise ValueError(f"observation names objects {unknown} not in the prior {prior.objects}")
    seen = set(observation.objects)
    return np.array(
        [
            o in seen
            and (
                o not in observation.estimates
                or observation.estimates[o].visibility > min_visibility
            )
            for o in prior.objects
        ],
        dtype=bool,
    )


def fuse_estimates(first: ObjectEstimate, second: ObjectEstimate) -> ObjectEstimate:
    """One estimate from two looks at the same object.

    Where both state a covariance: the precision-weighted (Kalman) mean and covariance
    over (x, y, z, yaw), the second look's yaw (and sides, where its footprint's long
    side lies along the other axis) first expressed in the first's terms modulo the box
    symmetry; variances are floored at :data:`~nesy_maniskill.symbolic.atoms.EXACT_STD`
    squared, so an exact (zero) covariance wins outright. Sizes are averaged with the
    same weights as the positions (the inverse mean position variance).

    Where either does not (its uncertainty is unknown, so the two cannot be weighed by
    precision): the visibility-weighted average of position and size, the yaw of the
    more visible look (the mean of two equivalent angles can be wrong), and no covariance.

    The fused visibility is the better of the two. Two unseen looks keep the first.
    """
    if first.name != second.name:
        raise ValueError(
            f"cannot fuse estimates of different objects {first.name!r}, {second.name!r}"
        )
    if first.covariance is not None and second.covariance is not None:
        return _fuse_gaussians(first, second)
    w1, w2 = max(first.visibility, 0.0), max(second.visibility, 0.0)
    if w1 + w2 == 0:
        return first

    def mix(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float]:
        return tuple(float((w1 * x + w2 * y) / (w1 + w2)) for x, y in zip(a, b, strict=True))

    return ObjectEstimate(
        name=first.name,
        position=mix(first.position, second.position),
        size=mix(first.size, second.size),
        yaw=first.yaw if w1 >= w2 else second.yaw,
        visibility=max(first.visibility, second.visibility),
    )


def estimate_distance2(first: ObjectEstimate, second: ObjectEstimate) -> float | None:
    """How far apart two estimates of one object lie, in their joint uncertainty.

    The squared Mahalanobis distance of their difference over (x, y, z, yaw) under the
    sum of their covariances (variances floored as :func:`fuse_estimates` floors them),
    ``second``'s yaw first expressed in ``first``'s terms modulo the box symmetry; where
    both describe the same pose it is chi-square distributed with 4 degrees of freedom,
    which is what a gate before :func:`fuse_estimates` tests. None where either states no
    covariance (the two cannot be weighed).
    """
    if first.name != second.name:
        raise ValueError(f"cannot compare estimates of different objects {first.name!r}, {second.name!r}")
    if first.covariance is None or second.covariance is None:
        return None
    yaw2, _ = _in_terms_of(first, second)
    cov = np.array(first.covariance) + np.array(second.covariance) + 2 * EXACT_STD**2 * np.eye(4)
    d = np.array([*second.position, yaw2]) - np.array([*first.position, first.yaw])
    return float(d @ np.linalg.solve(cov, d))


def _in_terms_of(reference: ObjectEstimate, other: ObjectEstimate) -> tuple[float, tuple[float, ...]]:
    """``other``'s yaw and size describing its box along ``reference``'s axes: turned by
    a quarter turn (sides swapped) where its long side lies along the other axis, then
    its yaw taken within a quarter turn of the reference's (a box is the same turned by
    half a turn)."""
    yaw, size = other.yaw, tuple(other.size)
    if (reference.size[0] >= reference.size[1]) != (size[0] >= size[1]):
        yaw, size = yaw + math.pi / 2, (size[1], size[0], size[2])
    return reference.yaw + wrap_angle(yaw - reference.yaw, math.pi), size


def _fuse_gaussians(first: ObjectEstimate, second: ObjectEstimate) -> ObjectEstimate:
    yaw2, size2 = _in_terms_of(first, second)
    floor = EXACT_STD**2 * np.eye(4)
    c1, c2 = np.array(first.covariance) + floor, np.array(second.covariance) + floor
    m1 = np.array([*first.position, first.yaw])
    m2 = np.array([*second.position, yaw2])
    i1, i2 = np.linalg.inv(c1), np.linalg.inv(c2)
    cov = np.linalg.inv(i1 + i2)
    mean = cov @ (i1 @ m1 + i2 @ m2)
    w1, w2 = 1.0 / np.trace(c1[:3, :3]), 1.0 / np.trace(c2[:3, :3])
    size = tuple(float((w1 * a + w2 * b) / (w1 + w2)) for a, b in zip(first.size, size2, strict=True))
    return ObjectEstimate(
        name=first.name,
        position=tuple(float(v) for v in mean[:3]),
        size=size,
        yaw=wrap_angle(float(mean[3]), math.pi),
        visibility=max(first.visibility, second.visibility),
        covariance=cov,
    )


def fuse(
    prior: ProbabilisticSymbolicState,
    observation: ProbabilisticSymbolicState,
    config: FusionConfig = FusionConfig(),
) -> ProbabilisticSymbolicState:
    """The posterior belief over ``prior.objects`` after ``observation``.

    ``observation`` may cover a subset of the objects (in any order); atoms over
    objects it did not see keep their prior probability, as do those objects' estimates.
    """
    seen = observed_objects(prior, observation, config.min_visibility)
    n = len(prior.objects)
    # positions of prior objects in the observation's arrays (0 where unseen; masked)
    where = np.array(
        [observation.index(o) if s else 0 for o, s in zip(prior.objects, seen, strict=True)]
    )
    base = math.log(config.base_rate) - math.log1p(-config.base_rate)
    probs = {}
    for rel in RELATIONS:
        p0 = np.asarray(prior.probs[rel], dtype=np.float64)
        if rel.arity == 1:
            obs, mask = np.asarray(observation.probs[rel])[where], seen
        else:
            obs = np.asarray(observation.probs[rel])[np.ix_(where, where)]
            mask = seen[:, None] & seen[None, :] & ~np.eye(n, dtype=bool)
        z = _logit(p0, config.eps) + _logit(obs, config.eps) - base
        post = 1.0 / (1.0 + np.exp(-np.clip(z, -config.max_logit, config.max_logit)))
        probs[rel] = np.where(mask, post, p0)
    estimates = dict(prior.estimates)
    for name, est in observation.estimates.items():
        estimates[name] = fuse_estimates(estimates[name], est) if name in estimates else est
    return ProbabilisticSymbolicState(prior.objects, probs, estimates)


def discount(
    belief: ProbabilisticSymbolicState, factor: float, config: FusionConfig = FusionConfig()
) -> ProbabilisticSymbolicState:
    """The belief with every log-odds (relative to the base rate) scaled by ``factor``.

    This is how an older belief is carried forward before new evidence is fused into it:
    ``factor`` < 1 moves every probability towards the base rate, so evidence gathered
    long ago cannot outweigh a new perception indefinitely.
    """
    if not 0.0 <= factor <= 1.0:
        raise ValueError(f"discount factor must lie in [0, 1], got {factor}")
    base = math.log(config.base_rate) - math.log1p(-config.base_rate)
    return belief.with_probs({
        rel: 1.0 / (1.0 + np.exp(-(factor * (_logit(np.asarray(p, dtype=np.float64), config.eps) - base) + base)))
        for rel, p in belief.probs.items()
    })


def fuse_all(
    looks: Sequence[ProbabilisticSymbolicState], config: FusionConfig = FusionConfig()
) -> ProbabilisticSymbolicState:
    """Fuse looks in order, the first being the prior for the rest."""
    if not looks:
        raise ValueError("need at least one look to fuse")
    belief = looks[0]
    for look in looks[1:]:
        belief = fuse(belief, look, config)
    return belief
