"""Belief builders shared by the symbolic tests, handed out as fixtures (importing a
conftest by name is ambiguous when several test folders have one)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    GroundAtom,
    ObjectEstimate,
    ProbabilisticSymbolicState,
)


def _make_belief(
    objects: tuple[str, ...],
    atoms: Mapping[GroundAtom, float] | None = None,
    default: float = 0.0,
    estimates: Mapping[str, ObjectEstimate] | None = None,
) -> ProbabilisticSymbolicState:
    """``default`` everywhere (0 on diagonals), ``atoms`` as given; symmetric relations
    get both orders."""
    n = len(objects)
    idx = {o: i for i, o in enumerate(objects)}
    probs = {}
    for rel in RELATIONS:
        arr = np.full((n,) if rel.arity == 1 else (n, n), default, dtype=np.float64)
        if rel.arity == 2:
            np.fill_diagonal(arr, 0.0)
        probs[rel] = arr
    for atom, p in (atoms or {}).items():
        where = tuple(idx[a] for a in atom.args)
        probs[atom.relation][where] = p
        if atom.relation.symmetric:
            probs[atom.relation][where[::-1]] = p
    return ProbabilisticSymbolicState(objects, probs, dict(estimates or {}))


def _random_belief(n: int, rng: np.random.Generator) -> ProbabilisticSymbolicState:
    """Uniform random probabilities (symmetric relations symmetric)."""
    probs = {}
    for rel in RELATIONS:
        p = rng.uniform(0.0, 1.0, (n,) if rel.arity == 1 else (n, n))
        if rel.arity == 2:
            if rel.symmetric:
                p = np.triu(p, 1) + np.triu(p, 1).T
            np.fill_diagonal(p, 0.0)
        probs[rel] = p
    return ProbabilisticSymbolicState(tuple(f"o{i}" for i in range(n)), probs)


@pytest.fixture
def make_belief():
    return _make_belief


@pytest.fixture
def random_belief():
    return _random_belief
