"""Which catalogue model each segment is: a calibrated classifier and a soft assignment.

The classifier is a multinomial logistic regression over the features of
:mod:`.features` (standardised), with one class per catalogue model and a ``none``
class for segments that are no object (arm remnants, table edges). It is trained
offline (:mod:`nesy_maniskill.jobs.train_identity`) and shipped as plain arrays in an ``.npz`` (no
pickle); its temperature was fitted on held-out crops (Guo et al., 2017, "On
Calibration of Modern Neural Networks"). At run time its probabilities are restricted
to the episode's models (and ``none``) and renormalised.

Segments and objects are then matched softly. Each object is at most one segment and
each segment at most one object, so the per-segment probabilities are made consistent
as the marginals of the distribution over one-to-one assignments (:func:`assign`),
the quantity the relation probabilities are averaged over.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import log_softmax

from nesy_maniskill.perception.rgbd.features import N_FEATURES
from nesy_maniskill.tasks.objects import CATALOGUE

NONE = "none"
CLASSES: tuple[str, ...] = (*(s.model_id for s in CATALOGUE), NONE)
_ASSETS = Path(__file__).resolve().parents[2] / "assets"
DEFAULT_PATH = _ASSETS / "rgbd_identity.npz"
MODEL_PATHS: dict[str, Path] = {"ycb": DEFAULT_PATH, "primitive": _ASSETS / "rgbd_identity_primitive.npz"}
"""The shipped model per catalogue looks (:attr:`~nesy_maniskill.tasks.objects.ObjectSpec.looks`):
the YCB models' textures and the stand-ins' flat colours are different distributions, so each
has its own fit, and a robot picks the one for the objects its database says it will meet."""


@dataclass(frozen=True, eq=False)
class IdentityModel:
    """Standardiser, logistic-regression weights and temperature over :data:`CLASSES`."""

    mean: np.ndarray  # (F,)
    scale: np.ndarray  # (F,)
    coef: np.ndarray  # (C, F)
    intercept: np.ndarray  # (C,)
    temperature: float
    classes: tuple[str, ...] = CLASSES

    def __post_init__(self) -> None:
        c, f = len(self.classes), N_FEATURES
        for name, shape in (("mean", (f,)), ("scale", (f,)), ("coef", (c, f)), ("intercept", (c,))):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"identity model {name} must be finite with shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        if not self.temperature > 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature!r}")

    def logits(self, x: np.ndarray) -> np.ndarray:
        """(S, C) calibrated logits of feature rows ``x`` (S, F)."""
        z = (np.asarray(x, dtype=np.float64) - self.mean) / self.scale
        return (z @ self.coef.T + self.intercept) / self.temperature

    def probabilities(self, x: np.ndarray, models: tuple[str, ...]) -> np.ndarray:
        """(S, len(models) + 1) probabilities over ``models`` (in that order) and ``none``."""
        unknown = [m for m in models if m not in self.classes]
        if unknown:
            raise ValueError(f"models {unknown} not known to the identity model; valid: {list(self.classes)}")
        cols = [self.classes.index(m) for m in (*models, NONE)]
        return np.exp(log_softmax(self.logits(x)[:, cols], axis=1))

    def save(self, path: str | Path) -> None:
        np.savez(
            path, mean=self.mean, scale=self.scale, coef=self.coef, intercept=self.intercept,
            temperature=np.float64(self.temperature), classes=np.array(self.classes),
        )

    @classmethod
    def load(cls, path: str | Path = DEFAULT_PATH) -> IdentityModel:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"no identity model at {path}; train one with "
                "`python -m nesy_maniskill.jobs.train_identity --out PATH`"
            )
        with np.load(path, allow_pickle=False) as data:
            return cls(
                mean=data["mean"], scale=data["scale"], coef=data["coef"],
                intercept=data["intercept"], temperature=float(data["temperature"]),
                classes=tuple(str(c) for c in data["classes"]),
            )


def assign(
    probs: np.ndarray, miss_weight: float = 0.1, iterations: int = 50, damping: float = 0.5
) -> np.ndarray:
    """(S, N) marginal probabilities that segment s is object o, from ``probs``
    (S, N + 1), the last column ``none`` (see module doc).

    The distribution is over one-to-one partial assignments, weighted by the product of
    ``probs[s, o]`` over matched pairs, ``probs[s, none]`` over unmatched segments and
    ``miss_weight`` over unseen objects. Its marginals (a permanent, #P-hard) are
    approximated by sum-product belief propagation on the matching's factor graph, the
    Bethe approximation (Huang & Jebara, 2009, "Approximating the Permanent with Belief
    Propagation"; Watanabe & Chertkov, 2010), in message-ratio form: segment ``s`` tells
    object ``o`` ``mu = p[s, o] / (p[s, none] + sum_{o' != o} p[s, o'] lam[s, o'])``,
    object ``o`` tells segment ``s`` ``lam = 1 / (miss_weight + sum_{s' != s} mu[s', o])``,
    and ``Q = mu lam / (1 + mu lam)``. Rows and columns are then scaled to sum to at
    most 1 (the rest: ``none`` / unseen).
    """
    p = np.asarray(probs, dtype=np.float64)
    s, n = p.shape[0], p.shape[1] - 1
    if s == 0 or n == 0:
        return np.zeros((s, n))
    p = np.maximum(p, 1e-9)  # no hypothesis impossible: keeps every ratio finite
    w, none = p[:, :n], p[:, n:]
    others_n = 1.0 - np.eye(n)  # sums over the others, without cancellation
    others_s = 1.0 - np.eye(s)
    lam = np.ones((s, n))
    for _ in range(iterations):
        mu = w / (none + (w * lam) @ others_n)
        new = 1.0 / (miss_weight + others_s @ mu)
        lam = damping * lam + (1.0 - damping) * new
    b = mu * lam
    q = b / (1.0 + b)
    q /= np.maximum(q.sum(axis=1, keepdims=True), 1.0)
    q /= np.maximum(q.sum(axis=0, keepdims=True), 1.0)
    return q
