"""Is a probability of 0.8 right 80 % of the time? Metrics, and maps that make it so.

Every threshold, entropy and look-again decision downstream takes the translator's
probabilities at face value; an over-confident translator silently breaks them all.
This module measures calibration (ECE, MCE, Brier, reliability diagrams) and fits
post-hoc maps of the logit, per relation if wanted:

* temperature scaling, ``z -> z / T`` (one parameter; keeps the ranking, so F1 at
  0.5 is unchanged and only confidence moves);
* Platt scaling, ``z -> a z + b`` (adds a bias for heads that are shifted).

Metrics are for binary events: the "confidence" of a bin is the mean predicted
probability that the atom holds and its "accuracy" the fraction of atoms in it that
do hold (the reliability diagram of the positive class). Bins are equal-width over
[0, 1], closed on the left, the last one also on the right.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar
from scipy.special import expit, log_expit

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.labels import paired_arrays

EPS = 1e-6
"""Probabilities are clipped to [EPS, 1 - EPS] before taking logits."""


# ---------------------------------------------------------------------- checks
def _check(probs: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(probs, dtype=np.float64)
    y = np.asarray(labels)
    if p.shape != y.shape:
        raise ValueError(f"probabilities {p.shape} and labels {y.shape} must have the same shape")
    if p.size == 0:
        raise ValueError("need at least one probability")
    if np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError("probabilities must be finite and in [0, 1]")
    if y.dtype != bool and not np.all((y == 0) | (y == 1)):
        raise ValueError("labels must be booleans or 0/1")
    return p.ravel(), y.ravel().astype(np.float64)


def _check_bins(n_bins: int) -> int:
    if isinstance(n_bins, bool) or not isinstance(n_bins, numbers.Integral) or n_bins < 1:
        raise ValueError(f"n_bins must be an integer >= 1, got {n_bins!r}")
    return int(n_bins)


def logit(p: np.ndarray, eps: float = EPS) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), eps, 1.0 - eps)
    return np.log(p) - np.log1p(-p)


# ---------------------------------------------------------------------- metrics
@dataclass(frozen=True, eq=False)
class Reliability:
    """Reliability-diagram data; empty bins have count 0 and NaN accuracy/confidence."""

    edges: np.ndarray  # (B + 1,)
    centres: np.ndarray  # (B,)
    accuracy: np.ndarray  # (B,) fraction of true atoms per bin
    confidence: np.ndarray  # (B,) mean predicted probability per bin
    counts: np.ndarray  # (B,)

    def to_dict(self) -> dict[str, list[float | None]]:
        """JSON-safe lists (NaN as None)."""

        def clean(a: np.ndarray) -> list[float | None]:
            return [None if np.isnan(v) else float(v) for v in a]

        return {
            "edges": clean(self.edges),
            "centres": clean(self.centres),
            "accuracy": clean(self.accuracy),
            "confidence": clean(self.confidence),
            "counts": [int(c) for c in self.counts],
        }


def reliability(probs: np.ndarray, labels: np.ndarray, n_bins: int = 10) -> Reliability:
    p, y = _check(probs, labels)
    b = _check_bins(n_bins)
    which = np.minimum((p * b).astype(np.intp), b - 1)
    counts = np.bincount(which, minlength=b)
    with np.errstate(invalid="ignore", divide="ignore"):
        acc = np.bincount(which, weights=y, minlength=b) / counts
        conf = np.bincount(which, weights=p, minlength=b) / counts
    edges = np.linspace(0.0, 1.0, b + 1)
    return Reliability(edges, (edges[:-1] + edges[1:]) / 2, acc, conf, counts)


def ece(probs: np.ndarray, labels: np.ndarray, n_bins: int = 10) -> float:
    """Expected calibration error: ``sum_b (n_b / N) |accuracy_b - confidence_b|``."""
    r = reliability(probs, labels, n_bins)
    full = r.counts > 0
    gap = np.abs(r.accuracy[full] - r.confidence[full])
    return float(np.sum(r.counts[full] * gap) / r.counts.sum())


def mce(probs: np.ndarray, labels: np.ndarray, n_bins: int = 10) -> float:
    """Maximum calibration error: the largest gap over non-empty bins."""
    r = reliability(probs, labels, n_bins)
    full = r.counts > 0
    return float(np.max(np.abs(r.accuracy[full] - r.confidence[full])))


def brier(probs: np.ndarray, labels: np.ndarray) -> float:
    """Mean squared error of the probabilities."""
    p, y = _check(probs, labels)
    return float(np.mean((p - y) ** 2))


def nll(probs: np.ndarray, labels: np.ndarray, eps: float = EPS) -> float:
    """Mean negative log-likelihood in nats (probabilities clipped to [eps, 1 - eps])."""
    p, y = _check(probs, labels)
    p = np.clip(p, eps, 1.0 - eps)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log1p(-p)))


# ---------------------------------------------------------------------- fitting
def _logit_nll(z: np.ndarray, y: np.ndarray) -> float:
    # -[y log s(z) + (1 - y) log s(-z)], stable for large |z|
    return float(-np.mean(y * log_expit(z) + (1 - y) * log_expit(-z)))


def _check_logits(logits: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = np.asarray(logits, dtype=np.float64)
    if np.any(~np.isfinite(z)):
        raise ValueError("logits must be finite")
    return z.ravel(), _check(np.zeros_like(z), labels)[1]


def fit_temperature(
    logits: np.ndarray, labels: np.ndarray, bounds: tuple[float, float] = (0.05, 20.0)
) -> float:
    """The temperature T minimising the NLL of ``sigmoid(z / T)``, searched in ``bounds``.

    The search is over log T (bounded Brent), which is what keeps separable data, whose
    NLL only falls as T -> 0, at the lower bound instead of running off.
    """
    z, y = _check_logits(logits, labels)
    lo, hi = bounds
    if not 0 < lo < hi:
        raise ValueError(f"temperature bounds must satisfy 0 < low < high, got {bounds}")
    res = minimize_scalar(
        lambda s: _logit_nll(z * np.exp(-s), y),
        bounds=(np.log(lo), np.log(hi)),
        method="bounded",
        options={"xatol": 1e-6},
    )
    return float(np.exp(res.x))


def fit_platt(logits: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` of ``sigmoid(a z + b)`` by Platt's method.

    Targets are Platt's smoothed labels ``(N+ + 1) / (N+ + 2)`` and ``1 / (N- + 2)``
    rather than 1 and 0, so that separable data gives a finite slope.
    """
    z, y = _check_logits(logits, labels)
    n_pos, n_neg = y.sum(), (1 - y).sum()
    t = np.where(y > 0, (n_pos + 1) / (n_pos + 2), 1 / (n_neg + 2))

    def loss(ab: np.ndarray) -> tuple[float, np.ndarray]:
        s = ab[0] * z + ab[1]
        val = -np.mean(t * log_expit(s) + (1 - t) * log_expit(-s))
        g = expit(s) - t
        return float(val), np.array([np.mean(g * z), np.mean(g)])

    res = minimize(loss, x0=np.array([1.0, 0.0]), jac=True, method="L-BFGS-B")
    return float(res.x[0]), float(res.x[1])


# ---------------------------------------------------------------------- calibrator
METHODS = ("identity", "temperature", "platt")


@dataclass(frozen=True)
class Calibrator:
    """Per-relation logit maps ``z -> scale * z + shift``, applied to whole beliefs.

    ``scales``/``shifts`` follow :data:`RELATIONS`. Temperature scaling has
    ``scale = 1 / T`` and no shift. Saved with a translator's settings through
    ``to_dict``/``from_dict`` (relation names as keys; plain floats).
    """

    method: str = "identity"
    scales: tuple[float, ...] = (1.0,) * len(RELATIONS)
    shifts: tuple[float, ...] = (0.0,) * len(RELATIONS)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown calibration method {self.method!r}; valid: {list(METHODS)}")
        for name in ("scales", "shifts"):
            vals = tuple(float(v) for v in getattr(self, name))
            if len(vals) != len(RELATIONS) or not all(np.isfinite(vals)):
                raise ValueError(f"{name} must be {len(RELATIONS)} finite numbers, got {vals}")
            object.__setattr__(self, name, vals)
        if any(s <= 0 for s in self.scales):
            raise ValueError(
                f"scales must be > 0 (a calibrator may not flip beliefs), got {self.scales}"
            )
        if self.method == "temperature" and any(s != 0 for s in self.shifts):
            raise ValueError("temperature scaling has no shift")

    def temperature(self, rel: Relation) -> float:
        return 1.0 / self.scales[RELATIONS.index(rel)]

    def calibrate(self, rel: Relation, probs: np.ndarray) -> np.ndarray:
        """Calibrated probabilities of ``rel`` (any shape)."""
        k = RELATIONS.index(rel)
        return expit(self.scales[k] * logit(probs) + self.shifts[k])

    def apply(self, belief: ProbabilisticSymbolicState) -> ProbabilisticSymbolicState:
        """The belief with every relation's probabilities mapped; diagonals stay 0.

        Relations whose map is the identity are passed through untouched (not even
        clipped), so a calibrator fitted on some relations leaves the others exact.
        """
        if self.method == "identity":
            return belief
        n = len(belief.objects)
        probs = {}
        for k, rel in enumerate(RELATIONS):
            if self.scales[k] == 1.0 and self.shifts[k] == 0.0:
                probs[rel] = belief.probs[rel]
                continue
            p = self.calibrate(rel, belief.probs[rel])
            if rel.arity == 2:
                p[np.eye(n, dtype=bool)] = 0.0
            probs[rel] = p
        return belief.with_probs(probs)

    def to_dict(self) -> dict:
        if self.method == "temperature":
            params = {rel.value: {"temperature": self.temperature(rel)} for rel in RELATIONS}
        else:
            params = {
                rel.value: {"a": self.scales[k], "b": self.shifts[k]}
                for k, rel in enumerate(RELATIONS)
            }
        return {"method": self.method, "relations": params}

    @classmethod
    def from_dict(cls, data: Mapping) -> Calibrator:
        """Inverse of :meth:`to_dict`; relations left out keep the identity map."""
        method = data.get("method", "identity")
        if method not in METHODS:
            raise ValueError(f"unknown calibration method {method!r}; valid: {list(METHODS)}")
        scales, shifts = [1.0] * len(RELATIONS), [0.0] * len(RELATIONS)
        for name, params in dict(data.get("relations", {})).items():
            k = RELATIONS.index(Relation.parse(str(name)))
            if method == "temperature":
                t = float(params["temperature"])
                if not t > 0:
                    raise ValueError(f"temperature of {name} must be > 0, got {t}")
                scales[k] = 1.0 / t
            else:
                scales[k], shifts[k] = float(params.get("a", 1.0)), float(params.get("b", 0.0))
        return cls(method, tuple(scales), tuple(shifts))


def fit_calibrator(
    beliefs: Sequence[ProbabilisticSymbolicState],
    truths: Sequence[SymbolicState],
    method: str = "temperature",
    per_relation: bool = True,
    relations: Iterable[Relation] = RELATIONS,
) -> Calibrator:
    """Fit a :class:`Calibrator` on validation (belief, truth) pairs.

    With ``per_relation`` each relation in ``relations`` gets its own map; otherwise one
    map is fitted on their pooled atoms and shared. Relations outside ``relations``, and
    relations without any atom in the data, keep the identity map.
    """
    if method not in METHODS:
        raise ValueError(f"unknown calibration method {method!r}; valid: {list(METHODS)}")
    rels = tuple(relations)
    scales, shifts = [1.0] * len(RELATIONS), [0.0] * len(RELATIONS)
    if method == "identity":
        return Calibrator()
    data = {rel: (logit(p), y) for rel, (p, y) in paired_arrays(beliefs, truths, rels).items()}
    data = {rel: zy for rel, zy in data.items() if zy[0].size}
    groups = [(rel,) for rel in data] if per_relation else [tuple(data)] if data else []
    for group in groups:
        z = np.concatenate([data[rel][0] for rel in group])
        y = np.concatenate([data[rel][1] for rel in group])
        if method == "temperature":
            a, b = 1.0 / fit_temperature(z, y), 0.0
        else:
            a, b = fit_platt(z, y)
            if a <= 0:
                raise ValueError(
                    f"Platt scaling of {[r.value for r in group]} found a non-positive slope "
                    f"({a:.3g}): these probabilities are anti-correlated with the truth"
                )
        for rel in group:
            scales[RELATIONS.index(rel)], shifts[RELATIONS.index(rel)] = a, b
    return Calibrator(method, tuple(scales), tuple(shifts))
