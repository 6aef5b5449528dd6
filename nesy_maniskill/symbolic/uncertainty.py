"""How uncertain a belief is, per atom and as one number for a state.

Policies decide whether to act or to look again from these numbers, and usually
only about the atoms their next step depends on (the goal atoms, ``Clear`` of the
object to pick, ...); :class:`AtomSubset` names those.

* Per atom: ``u = 1 - max(p, 1 - p)`` (0 = certain, 0.5 = coin flip).
* Independence: ``U = 1 - prod_i (1 - u_i)``, the chance that at least one atom's
  most likely value is wrong if atoms were independent.
* Dependency-aware: ``U_dep = sum_i H(X_i | X_N(i))`` in bits, from the MRF
  (:mod:`nesy_maniskill.symbolic.mrf`). An atom whose value its neighbours settle
  (``On(a, b)`` given ``Clear(b)``) adds little, however unsure the translator was
  about it alone.

Symmetric relations count once per unordered pair (``Touching(a, b)`` and
``Touching(b, a)`` are one fact).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    GroundAtom,
    ProbabilisticSymbolicState,
    Relation,
)
from nesy_maniskill.symbolic.mrf import (
    BPConfig,
    BPResult,
    MRFWeights,
    PairwiseMRF,
    build_mrf,
    loopy_bp,
    symmetric_fact_probs,
)
from nesy_maniskill.symbolic.mrf_measures import conditional_entropies


def atom_uncertainty(p: np.ndarray) -> np.ndarray:
    """``1 - max(p, 1 - p)`` elementwise."""
    p = np.asarray(p, dtype=np.float64)
    if np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError("probabilities must be finite and in [0, 1]")
    return 1.0 - np.maximum(p, 1.0 - p)


@dataclass(frozen=True)
class AtomSubset:
    """Which atoms a state uncertainty counts: all (default), whole relations, or a list.

    Give ``relations`` or ``atoms``, not both (a union of the two is a list of atoms).
    """

    relations: tuple[Relation, ...] | None = None
    atoms: tuple[GroundAtom, ...] | None = None

    def __post_init__(self) -> None:
        if self.relations is not None and self.atoms is not None:
            raise ValueError("give relations or atoms, not both")
        if self.relations is not None:
            rels = tuple(Relation.parse(r) if isinstance(r, str) else r for r in self.relations)
            object.__setattr__(self, "relations", rels)
        if self.atoms is not None:
            bad = [a for a in self.atoms if not isinstance(a, GroundAtom)]
            if bad:
                raise TypeError(f"atoms must be GroundAtom instances, got {bad}")
            object.__setattr__(self, "atoms", tuple(self.atoms))

    @classmethod
    def of_relations(cls, *relations: Relation | str) -> AtomSubset:
        return cls(relations=tuple(relations))

    @classmethod
    def of_atoms(cls, atoms: Iterable[GroundAtom]) -> AtomSubset:
        return cls(atoms=tuple(atoms))

    def masks(self, belief: ProbabilisticSymbolicState) -> dict[Relation, np.ndarray]:
        """Boolean arrays in ``belief``'s dense layout marking the counted atoms, each
        fact once (a symmetric pair on its ``row < column`` entry)."""
        n = len(belief.objects)
        canonical = {
            rel: np.ones(n, dtype=bool)
            if rel.arity == 1
            else (
                np.triu(np.ones((n, n), dtype=bool), 1) if rel.symmetric else ~np.eye(n, dtype=bool)
            )
            for rel in RELATIONS
        }
        if self.atoms is None:
            rels = RELATIONS if self.relations is None else self.relations
            return {
                rel: canonical[rel] if rel in rels else np.zeros_like(canonical[rel])
                for rel in RELATIONS
            }
        out = {rel: np.zeros_like(canonical[rel]) for rel in RELATIONS}
        for atom in self.atoms:
            where = tuple(belief.index(a) for a in atom.args)
            if atom.relation.symmetric:
                where = tuple(sorted(where))
            out[atom.relation][where] = True
        return out

    def variables(self, mrf: PairwiseMRF) -> np.ndarray:
        """The MRF variables of the counted atoms (each once)."""
        if mrf.layout is None:
            raise ValueError("this MRF has no atom layout; build it with build_mrf")
        if self.atoms is None:
            return mrf.layout.variables_of(RELATIONS if self.relations is None else self.relations)
        return np.unique([mrf.layout.variable(a) for a in self.atoms]).astype(np.intp)


ALL_ATOMS = AtomSubset()
_WEIGHTS = MRFWeights()
_BP = BPConfig()


def state_uncertainty(belief: ProbabilisticSymbolicState, subset: AtomSubset = ALL_ATOMS) -> float:
    """Independence state uncertainty ``U = 1 - prod(1 - u_i)`` over ``subset``.

    The product is taken in log space, so hundreds of nearly certain atoms neither
    underflow nor lose precision. An empty subset is certain (U = 0).
    """
    log_keep = 0.0
    for rel, mask in subset.masks(belief).items():
        p = np.asarray(belief.probs[rel], dtype=np.float64)
        if rel.symmetric:
            p = symmetric_fact_probs(p)
        log_keep += float(np.sum(np.log1p(-atom_uncertainty(p[mask]))))
    return float(-np.expm1(log_keep))


def dependency_uncertainty_from(
    mrf: PairwiseMRF,
    result: BPResult,
    subset: AtomSubset = ALL_ATOMS,
    max_neighbours: int = 10,
) -> float:
    """``sum_i H(X_i | X_N(i))`` in bits over ``subset``, from a BP run already made."""
    h = conditional_entropies(mrf, result, max_neighbours)
    return float(h[subset.variables(mrf)].sum())


def dependency_uncertainty(
    belief: ProbabilisticSymbolicState,
    subset: AtomSubset = ALL_ATOMS,
    weights: MRFWeights = _WEIGHTS,
    config: BPConfig = _BP,
    max_neighbours: int = 10,
) -> float:
    """Build the belief's MRF, run BP and sum the conditional entropies over ``subset``."""
    mrf = build_mrf(belief, weights, config.eps)
    return dependency_uncertainty_from(mrf, loopy_bp(mrf, config), subset, max_neighbours)
