"""Relation-specific decision thresholds, their scores, and the spatial check of ``On``.

One global threshold of 0.5 is wrong for a translator whose ``Touching`` head is
timid and whose ``LeftOf`` head is bold; a threshold per relation, chosen to maximise
F1 on validation scenes, fixes that without retraining. The scores here (precision,
recall, F1) are also what the benchmarks report, so they are vectorised over many
thresholds at once.

``On`` additionally gets a geometric sanity check: a learned head may claim that an
object rests on another one that is beside or above it; the object estimates can
veto that cheaply (:func:`validate_on`).
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.labels import paired_arrays

DEFAULT_GRID: tuple[float, ...] = tuple(np.round(np.arange(0.10, 0.90 + 1e-9, 0.05), 2).tolist())
"""0.10, 0.15, ..., 0.90: the candidate thresholds of :func:`fit_thresholds`."""


def _field(rel: Relation) -> str:
    return rel.name.lower()


@dataclass(frozen=True)
class Thresholds(Mapping[Relation, float]):
    """A threshold in (0, 1) per relation; an atom is believed true when ``p > threshold``.

    It is a ``Mapping[Relation, float]``, so it can be passed straight to
    :meth:`ProbabilisticSymbolicState.threshold`. ``to_dict``/``from_dict`` use the
    relation names (``"On"``, ...) as keys, which YAML and JSON keep as they are.
    """

    on: float = 0.5
    left_of: float = 0.5
    close_to: float = 0.5
    clear: float = 0.5
    touching: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, numbers.Real) or not np.isfinite(v) or not 0.0 < v < 1.0:
                raise ValueError(f"threshold {f.name}={v!r} must be a number in (0, 1)")
            object.__setattr__(self, f.name, float(v))

    def __getitem__(self, rel: Relation | str) -> float:
        return getattr(self, _field(Relation.parse(rel) if isinstance(rel, str) else rel))

    def __iter__(self) -> Iterator[Relation]:
        return iter(RELATIONS)

    def __len__(self) -> int:
        return len(RELATIONS)

    @classmethod
    def uniform(cls, value: float) -> Thresholds:
        return cls(**{_field(rel): value for rel in RELATIONS})

    def to_dict(self) -> dict[str, float]:
        return {rel.value: self[rel] for rel in RELATIONS}

    @classmethod
    def from_dict(cls, data: Mapping[str, float]) -> Thresholds:
        """Relations missing from ``data`` keep 0.5; unknown names raise."""
        if not isinstance(data, Mapping):
            raise TypeError(f"thresholds must be a mapping of relation name to float, got {data!r}")
        return cls(**{_field(Relation.parse(str(k))): v for k, v in data.items()})


# ---------------------------------------------------------------------- scores
def precision_recall_f1(
    predictions: np.ndarray, labels: np.ndarray, axis: int = -1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision, recall and F1 along ``axis`` (leading axes broadcast, e.g. one row per
    threshold).

    Empty cases follow "nothing claimed is nothing wrong": precision is 1 without any
    positive prediction, recall is 1 without any positive label, and F1 is 1 only when
    there is neither (otherwise F1 = 2TP / (2TP + FP + FN), which is 0 when TP = 0).
    """
    pred = np.asarray(predictions, dtype=bool)
    lab = np.asarray(labels, dtype=bool)
    try:
        pred, lab = np.broadcast_arrays(pred, lab)
    except ValueError:
        raise ValueError(
            f"predictions {pred.shape} and labels {lab.shape} do not broadcast"
        ) from None
    tp = np.sum(pred & lab, axis=axis, dtype=np.float64)
    fp = np.sum(pred & ~lab, axis=axis, dtype=np.float64)
    fn = np.sum(~pred & lab, axis=axis, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(tp + fp > 0, tp / (tp + fp), 1.0)
        recall = np.where(tp + fn > 0, tp / (tp + fn), 1.0)
        f1 = np.where(2 * tp + fp + fn > 0, 2 * tp / (2 * tp + fp + fn), 1.0)
    return precision, recall, f1


@dataclass(frozen=True)
class RelationScores:
    """Counts and scores of one relation at one threshold."""

    threshold: float
    tp: int
    fp: int
    fn: int
    tn: int
    precision: float
    recall: float
    f1: float


def _check_probs_labels(probs: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(probs, dtype=np.float64).ravel()
    lab = np.asarray(labels).ravel()
    if p.shape != lab.shape:
        raise ValueError(f"probabilities ({p.size}) and labels ({lab.size}) differ in length")
    if np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError("probabilities must be finite and in [0, 1]")
    if lab.dtype != bool and not np.all((lab == 0) | (lab == 1)):
        raise ValueError("labels must be booleans or 0/1")
    return p, lab.astype(bool)


def scores_at(probs: np.ndarray, labels: np.ndarray, threshold: float) -> RelationScores:
    """Confusion counts and P/R/F1 of ``p > threshold`` against ``labels``."""
    p, lab = _check_probs_labels(probs, labels)
    pred = p > threshold
    prec, rec, f1 = precision_recall_f1(pred, lab)
    return RelationScores(
        threshold=float(threshold),
        tp=int(np.sum(pred & lab)),
        fp=int(np.sum(pred & ~lab)),
        fn=int(np.sum(~pred & lab)),
        tn=int(np.sum(~pred & ~lab)),
        precision=float(prec),
        recall=float(rec),
        f1=float(f1),
    )


def relation_scores(
    beliefs: Sequence[ProbabilisticSymbolicState],
    truths: Sequence[SymbolicState],
    thresholds: float | Mapping[Relation, float] = 0.5,
) -> dict[Relation, RelationScores]:
    """Scores per relation of thresholded beliefs against their true states."""
    data = paired_arrays(beliefs, truths)
    th = thresholds if isinstance(thresholds, Mapping) else Thresholds.uniform(thresholds)
    return {rel: scores_at(p, lab, th[rel]) for rel, (p, lab) in data.items()}


# ---------------------------------------------------------------------- fitting
def _check_grid(grid: Iterable[float]) -> np.ndarray:
    g = np.asarray(tuple(grid), dtype=np.float64)
    if g.ndim != 1 or g.size == 0:
        raise ValueError("threshold grid must be a non-empty 1-D sequence")
    if np.any(~np.isfinite(g)) or np.any((g <= 0) | (g >= 1)):
        raise ValueError(f"threshold grid values must lie in (0, 1), got {g.tolist()}")
    return g


def best_threshold(
    probs: np.ndarray, labels: np.ndarray, grid: Iterable[float] = DEFAULT_GRID
) -> tuple[float, float]:
    """``(threshold, F1)`` maximising F1 over ``grid``.

    Ties (equal F1 up to 1e-12) go to the threshold closest to 0.5, and between two
    equally close ones to the higher: with no evidence either way, stay at the neutral
    threshold and prefer fewer false positives.
    """
    p, lab = _check_probs_labels(probs, labels)
    g = _check_grid(grid)
    _, _, f1 = precision_recall_f1(p[None, :] > g[:, None], lab[None, :])
    best = np.flatnonzero(f1 >= f1.max() - 1e-12)
    order = np.lexsort((-g[best], np.abs(g[best] - 0.5)))
    k = best[order[0]]
    return float(g[k]), float(f1[k])


def fit_thresholds(
    beliefs: Sequence[ProbabilisticSymbolicState],
    truths: Sequence[SymbolicState],
    grid: Iterable[float] = DEFAULT_GRID,
    relations: Iterable[Relation] = RELATIONS,
) -> Thresholds:
    """Per-relation F1-maximising thresholds on validation (belief, truth) pairs.

    Relations not in ``relations`` keep 0.5.
    """
    g = tuple(_check_grid(grid).tolist())
    data = paired_arrays(beliefs, truths, relations)
    chosen = {rel: best_threshold(p, lab, g)[0] for rel, (p, lab) in data.items()}
    return Thresholds(**{_field(rel): t for rel, t in chosen.items()})


# ---------------------------------------------------------------------- On geometry
@dataclass(frozen=True)
class OnGeometry:
    """The spatial preconditions of ``On(a, b)`` checked by :func:`validate_on`.

    ``On(a, b)`` needs a's centre higher than b's by more than ``min_z_gap`` and the
    centres' xy distance below ``max_xy_dist``. A violation of size ``v`` metres (the
    shortfall in height plus the excess in xy distance) multiplies the probability by
    ``exp(-v / decay)``: a few millimetres of estimation noise cost little, an object
    beside its claimed support (v = 2 cm at equal height) keeps ``exp(-2) = 14 %`` of its
    probability with the default 1 cm decay, one clearly below it almost nothing.
    """

    min_z_gap: float = 0.02
    max_xy_dist: float = 0.15
    decay: float = 0.01

    def __post_init__(self) -> None:
        for name in ("min_z_gap", "max_xy_dist", "decay"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0 or (name == "decay" and v == 0):
                raise ValueError(
                    f"{name}={v!r} must be finite and {'> 0' if name == 'decay' else '>= 0'}"
                )

    def to_dict(self) -> dict[str, float]:
        return {"min_z_gap": self.min_z_gap, "max_xy_dist": self.max_xy_dist, "decay": self.decay}


def on_violation(positions: np.ndarray, geometry: OnGeometry = OnGeometry()) -> np.ndarray:
    """(N, N) violation sizes in metres of ``On(row, column)`` for (N, 3) centre positions."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
    dz = pos[:, None, 2] - pos[None, :, 2]
    dxy = np.linalg.norm(pos[:, None, :2] - pos[None, :, :2], axis=-1)
    return np.maximum(0.0, geometry.min_z_gap - dz) + np.maximum(0.0, dxy - geometry.max_xy_dist)


def validate_on(
    belief: ProbabilisticSymbolicState, geometry: OnGeometry = OnGeometry()
) -> ProbabilisticSymbolicState:
    """Scale down ``On`` probabilities that contradict the object position estimates.

    Only pairs where both objects have an :class:`ObjectEstimate` are checked; the rest
    keep their probability. Only ``On`` changes; the MRF (``mrf.refine``) is what
    carries the correction over to ``Clear`` and ``Touching``.
    """
    have = np.array([o in belief.estimates for o in belief.objects], dtype=bool)
    if not have.any():
        return belief
    pos = np.array(
        [
            belief.estimates[o].position if h else (0.0, 0.0, 0.0)
            for o, h in zip(belief.objects, have, strict=True)
        ],
        dtype=np.float64,
    )
    factor = np.exp(-on_violation(pos, geometry) / geometry.decay)
    factor[~(have[:, None] & have[None, :])] = 1.0
    probs = dict(belief.probs)
    probs[Relation.ON] = np.asarray(belief.probs[Relation.ON], dtype=np.float64) * factor
    return belief.with_probs(probs)
