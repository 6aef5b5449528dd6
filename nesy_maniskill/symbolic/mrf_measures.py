"""What a solved atom MRF says about uncertainty: conditional entropies, and the exact oracle.

Kept apart from :mod:`nesy_maniskill.symbolic.mrf` because these are *measures* over a
model and its BP solution (the dependency-aware uncertainty of
:mod:`nesy_maniskill.symbolic.uncertainty` reads them), while that module builds the model
and runs inference; the enumeration oracle is what the BP-based numbers are tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import xlogy

from nesy_maniskill.symbolic.mrf import BPResult, PairwiseMRF

_LN2 = float(np.log(2.0))


def _binary_entropy_bits(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
    return np.nan_to_num(h, nan=0.0)


def conditional_entropies(
    mrf: PairwiseMRF, result: BPResult, max_neighbours: int = 10
) -> np.ndarray:
    """H(X_i | X_N(i)) in bits for every variable, from BP's pairwise beliefs.

    The joint of a variable and its neighbours is taken in the star form the pairwise
    beliefs imply, ``q(x_i, x_N) = b_i(x_i) prod_j b_ij(x_i, x_j) / b_i(x_i)``
    (neighbours independent given x_i), and ``H = E_q[H(X_i | x_N)]`` is summed over
    all 2^d neighbour values. On a tree that star form is the true local joint, so the
    result is exact there. A variable with more than ``max_neighbours`` neighbours is
    conditioned on the ``max_neighbours`` most informative ones (largest pairwise mutual
    information), which can only over-state its entropy (conditioning on less leaves
    more uncertainty) and keeps the cost at 2^max_neighbours per variable (10: ~5 ms for
    10 objects, where only ``On`` atoms, with 13 neighbours, are capped).
    """
    if not isinstance(max_neighbours, int) or not 0 <= max_neighbours <= 20:
        raise ValueError(f"max_neighbours must be an integer in [0, 20], got {max_neighbours!r}")
    n, m = mrf.n_vars, mrf.n_edges
    if result.marginals.shape != (n,) or result.pairwise.shape != (m, 2, 2):
        raise ValueError("BP result does not belong to this MRF (shapes differ)")
    b = np.clip(result.marginals, 1e-300, 1.0)
    logb_i = np.stack([np.log1p(-np.minimum(b, 1 - 1e-16)), np.log(b)], axis=1)  # (V, 2)
    # directed view: d < m sees edge d from u, d >= m from v; pw[d, x_src, x_dst]
    pw = np.clip(
        np.concatenate([result.pairwise, result.pairwise.transpose(0, 2, 1)]), 1e-300, None
    )
    src = np.concatenate([mrf.edges[:, 0], mrf.edges[:, 1]])
    log_cond = np.log(pw) - np.log(pw.sum(axis=2, keepdims=True))  # log b(x_dst | x_src)
    joint = pw / pw.sum(axis=(1, 2), keepdims=True)
    pi = joint.sum(axis=2, keepdims=True)
    pj = joint.sum(axis=1, keepdims=True)
    mi = np.sum(joint * (np.log(joint) - np.log(pi) - np.log(pj)), axis=(1, 2))

    order = np.lexsort((-mi, src))  # grouped by variable, most informative first
    deg = np.bincount(src, minlength=n)
    start = np.concatenate([[0], np.cumsum(deg)[:-1]])
    rank = np.arange(2 * m) - start[src[order]]
    keep = rank < max_neighbours
    slots = np.full((n, max(max_neighbours, 1)), -1)
    slots[src[order][keep], rank[keep]] = order[keep]
    used = np.minimum(deg, max_neighbours)

    out = np.zeros(n)
    for d in np.unique(used):
        vars_d = np.flatnonzero(used == d)
        if d == 0:
            out[vars_d] = _binary_entropy_bits(result.marginals[vars_d])
            continue
        bits = ((np.arange(2**d)[:, None] >> np.arange(d)[None, :]) & 1).astype(np.float64)
        chunk = max(1, (1 << 20) // (2**d))
        for lo in range(0, len(vars_d), chunk):
            vs = vars_d[lo : lo + chunk]
            dirs = slots[vs, :d]  # (k, d)
            lc = log_cond[dirs]  # (k, d, 2 x_i, 2 x_j)
            logs = []
            for xi in (0, 1):
                base = logb_i[vs, xi] + lc[:, :, xi, 0].sum(axis=1)
                logs.append(base[:, None] + (lc[:, :, xi, 1] - lc[:, :, xi, 0]) @ bits.T)
            l0, l1 = logs
            p0, p1 = np.exp(l0), np.exp(l1)
            # H(X_i | x_N) weighted by q(x_N) = p0 + p1: -sum p log p + sum q log q
            h_nats = xlogy(p0 + p1, p0 + p1).sum(axis=1) - (p0 * l0 + p1 * l1).sum(axis=1)
            out[vs] = h_nats / _LN2
    return np.maximum(out, 0.0)


# ---------------------------------------------------------------------- exact oracle
@dataclass(frozen=True, eq=False)
class ExactResult:
    """Exact quantities by enumeration: marginals (V,), pairwise (E, 2, 2), conditional
    entropies H(X_i | X_N(i)) in bits (V,), log partition function, MAP assignment."""

    marginals: np.ndarray
    pairwise: np.ndarray
    conditional_entropies: np.ndarray
    log_partition: float
    map_assignment: np.ndarray


def exact_inference(mrf: PairwiseMRF, max_vars: int = 20) -> ExactResult:
    """Enumerate all 2^V assignments (refused above ``max_vars`` variables)."""
    n, m = mrf.n_vars, mrf.n_edges
    if n > max_vars:
        raise ValueError(f"exact inference over {n} variables refused (max_vars={max_vars})")
    x = ((np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)
    logw = -mrf.energy(x)
    log_z = float(np.logaddexp.reduce(logw))
    p = np.exp(logw - log_z)
    marginals = p @ x
    pairwise = np.zeros((m, 2, 2))
    for a in (0, 1):
        for c in (0, 1):
            hit = (x[:, mrf.edges[:, 0]] == a) & (x[:, mrf.edges[:, 1]] == c)
            pairwise[:, a, c] = p @ hit
    neighbours = [set() for _ in range(n)]
    for a, c in mrf.edges:
        neighbours[a].add(int(c))
        neighbours[c].add(int(a))
    cond = np.zeros(n)
    for i in range(n):
        nb = sorted(neighbours[i])
        key = x[:, nb].astype(np.int64) @ (1 << np.arange(len(nb), dtype=np.int64))
        joint = np.bincount(2 * key + x[:, i], weights=p, minlength=2 ** (len(nb) + 1))
        marg = np.bincount(key, weights=p, minlength=2 ** len(nb))
        with np.errstate(divide="ignore", invalid="ignore"):
            h_joint = -np.nansum(np.where(joint > 0, joint * np.log2(joint), 0.0))
            h_marg = -np.nansum(np.where(marg > 0, marg * np.log2(marg), 0.0))
        cond[i] = h_joint - h_marg
    return ExactResult(
        marginals=marginals,
        pairwise=pairwise,
        conditional_entropies=np.maximum(cond, 0.0),
        log_partition=log_z,
        map_assignment=x[int(np.argmax(logw))],
    )
