"""Beliefs paired with ground truth as flat arrays per relation.

Thresholds, calibration and benchmarks all score many beliefs against their true
states. They share this one flattening so that every metric counts the same atoms:
every ground atom of :func:`~nesy_maniskill.symbolic.atoms.all_ground_atoms`, i.e. the
off-diagonal entries of binary relations (both orders) and every entry of ``Clear``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)


def truth_arrays(state: SymbolicState) -> dict[Relation, np.ndarray]:
    """Boolean arrays per relation, laid out like :class:`ProbabilisticSymbolicState`."""
    n = len(state.objects)
    idx = {o: i for i, o in enumerate(state.objects)}
    out = {rel: np.zeros((n,) if rel.arity == 1 else (n, n), dtype=bool) for rel in RELATIONS}
    for atom in state.atoms:
        out[atom.relation][tuple(idx[a] for a in atom.args)] = True
    return out


def atom_entries(arr: np.ndarray) -> np.ndarray:
    """The entries of a dense relation array that are atoms: all of a 1-D array,
    the off-diagonal of a square one (row-major)."""
    arr = np.asarray(arr)
    if arr.ndim == 1:
        return arr
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(f"relation array must be (N,) or (N, N), got shape {arr.shape}")
    return arr[~np.eye(arr.shape[0], dtype=bool)]


def paired_arrays(
    beliefs: Sequence[ProbabilisticSymbolicState],
    truths: Sequence[SymbolicState],
    relations: Iterable[Relation] = RELATIONS,
) -> dict[Relation, tuple[np.ndarray, np.ndarray]]:
    """``{relation: (probabilities, labels)}`` concatenated over all (belief, truth) pairs.

    Beliefs and truths are matched by position and must name the same objects in the
    same order, otherwise the dense arrays would silently compare different atoms.
    """
    if len(beliefs) != len(truths):
        raise ValueError(f"got {len(beliefs)} beliefs but {len(truths)} true states")
    rels = tuple(relations)
    probs: dict[Relation, list[np.ndarray]] = {rel: [] for rel in rels}
    labels: dict[Relation, list[np.ndarray]] = {rel: [] for rel in rels}
    for k, (belief, truth) in enumerate(zip(beliefs, truths, strict=True)):
        if tuple(belief.objects) != tuple(truth.objects):
            raise ValueError(
                f"pair {k}: belief objects {belief.objects} differ from truth objects {truth.objects}"
            )
        t = truth_arrays(truth)
        for rel in rels:
            probs[rel].append(atom_entries(np.asarray(belief.probs[rel], dtype=np.float64)))
            labels[rel].append(atom_entries(t[rel]))
    return {
        rel: (
            np.concatenate(probs[rel]) if probs[rel] else np.zeros(0),
            np.concatenate(labels[rel]) if labels[rel] else np.zeros(0, dtype=bool),
        )
        for rel in rels
    }
