"""A pairwise binary Markov random field over ground atoms, and inference in it.

The translator scores every atom on its own, so its belief can say ``On(a, b)`` and
``Clear(b)`` are both likely. The relations are not independent: their ground-truth
definitions (:mod:`nesy_maniskill.symbolic.predicates`) tie them together. This module
turns those ties into soft pairwise constraints and lets loopy belief propagation
trade them off against the translator's evidence.

Model. One binary variable per distinct ground atom; a symmetric relation's ``(a, b)``
and ``(b, a)`` are one variable whose evidence is the mean of the two logits (two
reads of one fact; adding them would count the evidence twice). With ``p_i`` the
translator's probability (clipped to ``[eps, 1 - eps]``) and ``w_f >= 0`` a family
weight, the energy of an assignment ``x`` in nats is

    E(x) = - sum_i log p_i^{x_i} (1 - p_i)^{1 - x_i}  +  sum_f w_f * [x violates f]

and ``P(x) ~ exp(-E(x))``. Factor families (all derived from the predicate definitions):

* ``clear_exclusion``: ``On(a, b)`` and ``Clear(b)`` are not both true.
* ``on_touching``: ``On(a, b)`` implies ``Touching(a, b)``.
* ``on_antisymmetry``: ``On(a, b)`` and ``On(b, a)`` are not both true.
* ``single_support``: ``On(a, b)`` and ``On(a, c)`` are not both true (one support).
* ``left_of_antisymmetry``: ``LeftOf(a, b)`` and ``LeftOf(b, a)`` are not both true.
* ``on_left_of_exclusion``: a stacked pair is in no ``LeftOf`` relation either way.

"``Clear(b)`` if nothing is on b" would need a factor over all ``On(., b)`` at once and
is left out to keep the model pairwise; exclusion covers its common failure.

Inference is sum-product loopy BP with messages stored as log-ratios
``log m(1) - log m(0)`` (binary variables need one number per directed edge), updated
in parallel over all edges with numpy and damped as ``m <- d m_old + (1 - d) m_new``.
It is exact on trees; :func:`nesy_maniskill.symbolic.mrf_measures.exact_inference`
enumerates small graphs as the oracle.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    GroundAtom,
    ProbabilisticSymbolicState,
    Relation,
)


# ---------------------------------------------------------------------- configs
@dataclass(frozen=True)
class MRFWeights:
    """Penalty in nats for violating one factor of each family; 0 leaves the family out.

    exp(-w) is how much less likely a violating assignment becomes: the defaults make
    definitional contradictions (``On`` with ``Clear`` of the support, mutual ``On``,
    mutual ``LeftOf``) about 50x less likely and the softer physical ones 7-20x.
    """

    clear_exclusion: float = 4.0
    on_touching: float = 3.0
    on_antisymmetry: float = 4.0
    single_support: float = 3.0
    left_of_antisymmetry: float = 4.0
    on_left_of_exclusion: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
                raise ValueError(f"MRF weight {f.name}={v!r} must be a finite number >= 0")

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, float]) -> MRFWeights:
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(valid))
        if unknown:
            raise ValueError(f"unknown MRF weight(s) {unknown}; valid: {valid}")
        return cls(**{k: float(v) for k, v in data.items()})


@dataclass(frozen=True)
class BPConfig:
    """Loopy BP settings.

    ``damping`` in [0, 1) is the share of the old message kept each sweep (damping
    stops the oscillation that exclusion cycles cause); BP stops when no message
    log-ratio moves by more than ``tol`` or after ``max_iters`` sweeps. ``eps`` clips
    input probabilities so that 0 and 1 stay strong but finite evidence.
    """

    damping: float = 0.5
    tol: float = 1e-6
    max_iters: int = 200
    eps: float = 1e-6

    def __post_init__(self) -> None:
        if not 0.0 <= self.damping < 1.0:
            raise ValueError(f"damping must lie in [0, 1), got {self.damping}")
        if not self.tol > 0:
            raise ValueError(f"tol must be > 0, got {self.tol}")
        if not isinstance(self.max_iters, int) or self.max_iters < 1:
            raise ValueError(f"max_iters must be an integer >= 1, got {self.max_iters!r}")
        _check_eps(self.eps)


def _check_eps(eps: float) -> None:
    if not 0.0 < eps < 0.5:
        raise ValueError(f"eps must lie in (0, 0.5), got {eps}")


def _logit(p: np.ndarray, eps: float) -> np.ndarray:
    p = np.clip(p, eps, 1.0 - eps)
    return np.log(p) - np.log1p(-p)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def symmetric_fact_probs(p: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """One probability per unordered pair of a symmetric relation's (N, N) array.

    Where ``p[a, b]`` and ``p[b, a]`` differ, they are two reads of one fact and are
    combined as the mean of their logits; where they agree, the value is kept exactly.
    """
    p = np.asarray(p, dtype=np.float64)
    mean = _sigmoid(0.5 * (_logit(p, eps) + _logit(p.T, eps)))
    return np.where(p == p.T, p, mean)


EXCLUSION = np.array([[0.0, 0.0], [0.0, -1.0]])
"""Log-potential table (per unit weight) of "not both": ``T[x_u, x_v]``."""
IMPLICATION = np.array([[0.0, 0.0], [-1.0, 0.0]])
"""Log-potential table (per unit weight) of "u implies v"."""


# ---------------------------------------------------------------------- the model
@dataclass(frozen=True, eq=False)
class AtomLayout:
    """Which ground atom each MRF variable stands for.

    ``index[rel]`` maps the dense belief layout to variable numbers (-1 on the
    diagonal; both orders of a symmetric pair give the same number).
    """

    objects: tuple[str, ...]
    var_relation: np.ndarray  # (V,) position in RELATIONS
    var_args: np.ndarray  # (V, 2) object indices; column 1 is -1 for Clear
    index: Mapping[Relation, np.ndarray]

    def atom(self, i: int) -> GroundAtom:
        rel = RELATIONS[int(self.var_relation[i])]
        return GroundAtom(rel, tuple(self.objects[int(k)] for k in self.var_args[i][: rel.arity]))

    def variable(self, atom: GroundAtom) -> int:
        """The variable of ``atom`` (either order of a symmetric relation)."""
        pos = {o: k for k, o in enumerate(self.objects)}
        try:
            where = tuple(pos[a] for a in atom.args)
        except KeyError:
            raise KeyError(f"{atom} names objects outside {self.objects}") from None
        return int(self.index[atom.relation][where])

    def variables_of(self, relations: Iterable[Relation]) -> np.ndarray:
        codes = [RELATIONS.index(r) for r in relations]
        return np.flatnonzero(np.isin(self.var_relation, codes))


@dataclass(frozen=True, eq=False)
class PairwiseMRF:
    """Binary variables with evidence and pairwise factors, as flat arrays.

    ``unary[i]`` is the evidence log-odds of variable i; factor e joins
    ``edges[e] = (u, v)`` with log-potential ``tables[e, x_u, x_v]`` of family
    ``family_names[edge_family[e]]``; at most one factor joins any pair (the star
    form behind :func:`conditional_entropies` counts each neighbour once). ``layout`` ties variables to atoms when the MRF was
    built from a belief (:func:`build_mrf`); hand-made graphs (tests, other models)
    leave it ``None``.
    """

    unary: np.ndarray  # (V,)
    edges: np.ndarray  # (E, 2)
    tables: np.ndarray  # (E, 2, 2)
    edge_family: np.ndarray | None = None  # (E,), default all 0
    family_names: tuple[str, ...] = ("custom",)
    layout: AtomLayout | None = None

    def __post_init__(self) -> None:
        h = np.asarray(self.unary, dtype=np.float64)
        e = np.asarray(self.edges, dtype=np.intp).reshape(-1, 2)
        t = np.asarray(self.tables, dtype=np.float64)
        if h.ndim != 1 or not np.all(np.isfinite(h)):
            raise ValueError(f"unary must be a finite 1-D array of log-odds, got shape {h.shape}")
        if t.shape != (len(e), 2, 2) or not np.all(np.isfinite(t)):
            raise ValueError(f"tables must be finite with shape ({len(e)}, 2, 2), got {t.shape}")
        if len(e) and (e.min() < 0 or e.max() >= len(h) or np.any(e[:, 0] == e[:, 1])):
            raise ValueError(f"edges must join two distinct variables in [0, {len(h)})")
        if len(np.unique(np.sort(e, axis=1), axis=0)) != len(e):
            raise ValueError("at most one factor per pair of variables (add their tables)")
        fam = (
            np.zeros(len(e), np.intp)
            if self.edge_family is None
            else np.asarray(self.edge_family, np.intp)
        )
        if fam.shape != (len(e),) or (
            len(fam) and not 0 <= fam.min() <= fam.max() < len(self.family_names)
        ):
            raise ValueError("edge_family must give every edge a position in family_names")
        object.__setattr__(self, "unary", h)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "tables", t)
        object.__setattr__(self, "edge_family", fam)

    @property
    def n_vars(self) -> int:
        return len(self.unary)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def degree(self) -> np.ndarray:
        return np.bincount(self.edges.ravel(), minlength=self.n_vars)

    def energy(self, x: np.ndarray) -> np.ndarray:
        """E(x) in nats for assignments ``x`` of shape (..., V) (see module docstring)."""
        x = self._check_assignment(x)
        h = self.unary
        # -log sigmoid(h) = softplus(-h), -log(1 - sigmoid(h)) = softplus(h)
        unary = np.where(x, np.logaddexp(0.0, -h), np.logaddexp(0.0, h)).sum(axis=-1)
        return unary - self._pair_terms(x).sum(axis=-1)

    def violations(self, x: np.ndarray) -> np.ndarray:
        """How many factors assignments ``x`` (..., V) violate (log-potential below 0)."""
        return (self._pair_terms(self._check_assignment(x)) < 0).sum(axis=-1)

    def _check_assignment(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=bool)
        if x.shape[-1:] != (self.n_vars,):
            raise ValueError(f"assignments must end in {self.n_vars} variables, got {x.shape}")
        return x

    def _pair_terms(self, x: np.ndarray) -> np.ndarray:
        xu = x[..., self.edges[:, 0]].astype(np.intp)
        xv = x[..., self.edges[:, 1]].astype(np.intp)
        return self.tables[np.arange(self.n_edges), xu, xv]

    def to_belief(
        self, marginals: np.ndarray, template: ProbabilisticSymbolicState
    ) -> ProbabilisticSymbolicState:
        """Write per-variable marginals into ``template``'s dense layout.

        Atoms that no factor touches keep the template's probability exactly (their
        marginal would only be the clipped evidence).
        """
        if self.layout is None:
            raise ValueError("this MRF has no atom layout; build it with build_mrf")
        m = np.asarray(marginals, dtype=np.float64)
        if m.shape != (self.n_vars,):
            raise ValueError(f"marginals must have shape ({self.n_vars},), got {m.shape}")
        if tuple(template.objects) != self.layout.objects:
            raise ValueError(
                f"template objects {template.objects} differ from {self.layout.objects}"
            )
        linked = self.degree() > 0
        probs = {}
        for rel in RELATIONS:
            arr = np.array(template.probs[rel], dtype=np.float64)
            idx = self.layout.index[rel]
            put = (idx >= 0) & linked[np.maximum(idx, 0)]
            arr[put] = m[idx[put]]
            probs[rel] = arr
        return template.with_probs(probs)


def build_mrf(
    belief: ProbabilisticSymbolicState, weights: MRFWeights = MRFWeights(), eps: float = 1e-6
) -> PairwiseMRF:
    """The MRF of ``belief``'s atoms with evidence from its probabilities."""
    _check_eps(eps)
    n = len(belief.objects)
    off = ~np.eye(n, dtype=bool)
    index: dict[Relation, np.ndarray] = {}
    rel_codes, args, unary = [], [], []
    count = 0
    for code, rel in enumerate(RELATIONS):
        p = np.asarray(belief.probs[rel], dtype=np.float64)
        if rel.arity == 1:
            a, b = np.arange(n), np.full(n, -1)
            idx = count + np.arange(n)
            h = _logit(p, eps)
        else:
            a, b = np.triu_indices(n, 1) if rel.symmetric else np.nonzero(off)
            idx = np.full((n, n), -1)
            idx[a, b] = count + np.arange(len(a))
            if rel.symmetric:
                idx[b, a] = idx[a, b]
                h = _logit(symmetric_fact_probs(p, eps)[a, b], eps)
            else:
                h = _logit(p[a, b], eps)
        index[rel] = idx
        rel_codes.append(np.full(len(a), code))
        args.append(np.stack([a, b], axis=1))
        unary.append(h)
        count += len(a)

    on, clear = index[Relation.ON], index[Relation.CLEAR]
    touch, left = index[Relation.TOUCHING], index[Relation.LEFT_OF]
    ia, ib = np.nonzero(off)  # ordered pairs a != b
    ua, ub = np.triu_indices(n, 1)  # unordered pairs a < b
    A, B, C = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    tri = (B < C) & (A != B) & (A != C)
    families: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {
        "clear_exclusion": (on[ia, ib], clear[ib], EXCLUSION),
        "on_touching": (on[ia, ib], touch[ia, ib], IMPLICATION),
        "on_antisymmetry": (on[ua, ub], on[ub, ua], EXCLUSION),
        "single_support": (on[A[tri], B[tri]], on[A[tri], C[tri]], EXCLUSION),
        "left_of_antisymmetry": (left[ua, ub], left[ub, ua], EXCLUSION),
        "on_left_of_exclusion": (
            np.concatenate([on[ia, ib], on[ia, ib]]),
            np.concatenate([left[ia, ib], left[ib, ia]]),
            EXCLUSION,
        ),
    }
    names = tuple(families)
    edges, tables, fam = [], [], []
    for code, (name, (u, v, table)) in enumerate(families.items()):
        w = getattr(weights, name)
        if w == 0 or len(u) == 0:
            continue
        edges.append(np.stack([u, v], axis=1))
        tables.append(np.broadcast_to(w * table, (len(u), 2, 2)))
        fam.append(np.full(len(u), code))
    layout = AtomLayout(
        objects=tuple(belief.objects),
        var_relation=np.concatenate(rel_codes).astype(np.intp),
        var_args=np.concatenate(args).astype(np.intp),
        index=index,
    )
    return PairwiseMRF(
        unary=np.concatenate(unary),
        edges=np.concatenate(edges) if edges else np.zeros((0, 2), np.intp),
        tables=np.concatenate(tables) if tables else np.zeros((0, 2, 2)),
        edge_family=np.concatenate(fam) if fam else np.zeros(0, np.intp),
        family_names=names,
        layout=layout,
    )


# ---------------------------------------------------------------------- loopy BP
@dataclass(frozen=True)
class BPReport:
    """What one run of BP did.

    Energies are those of the *rounded* assignments, under the full model: "before"
    rounds the evidence alone (each atom true iff ``p > 0.5``), "after" rounds the BP
    marginals. A positive :attr:`energy_decrease` means the refined belief's most
    likely reading is more coherent with the evidence *and* the constraints together.
    """

    iterations: int
    converged: bool
    max_delta: float
    energy_before: float
    energy_after: float
    violations_before: int
    violations_after: int

    @property
    def energy_decrease(self) -> float:
        return self.energy_before - self.energy_after


@dataclass(frozen=True, eq=False)
class BPResult:
    """Marginals ``P(x_i = 1)`` (V,), pairwise beliefs ``P(x_u, x_v)`` (E, 2, 2), report."""

    marginals: np.ndarray
    pairwise: np.ndarray
    report: BPReport


def loopy_bp(mrf: PairwiseMRF, config: BPConfig = BPConfig()) -> BPResult:
    """Damped parallel sum-product BP (see the module docstring for the scheme)."""
    n, m = mrf.n_vars, mrf.n_edges
    h = mrf.unary
    u, v = mrf.edges[:, 0], mrf.edges[:, 1]
    src = np.concatenate([u, v])
    dst = np.concatenate([v, u])
    t = np.concatenate([mrf.tables, mrf.tables.transpose(0, 2, 1)])  # t[d, x_src, x_dst]
    # m(x_dst) = sum_x exp(t[x, x_dst]) q(x) with q the cavity; as a ratio, in exp space
    # (two logaddexp calls cost 4x more); |cavity| is capped at 50 so exp cannot
    # overflow, and beyond that the message is saturated to within e^-50 anyway.
    e00, e01, e10, e11 = (np.exp(t[:, a, c]) for a in (0, 1) for c in (0, 1))
    rev = np.concatenate([np.arange(m) + m, np.arange(m)])
    msg = np.zeros(2 * m)
    iterations, delta, converged = 0, 0.0, m == 0
    while not converged and iterations < config.max_iters:
        iterations += 1
        total = h + np.bincount(dst, weights=msg, minlength=n)
        cav = total[src] - msg[rev]
        ec = np.exp(np.minimum(np.maximum(cav, -50.0), 50.0))
        new = np.log((e01 + ec * e11) / (e00 + ec * e10))
        new = config.damping * msg + (1.0 - config.damping) * new
        delta = float(np.max(np.abs(new - msg)))
        msg = new
        converged = delta < config.tol
    total = h + np.bincount(dst, weights=msg, minlength=n)
    marginals = _sigmoid(total)
    cav = total[src] - msg[rev]
    logb = mrf.tables + cav[:m, None, None] * np.array([0.0, 1.0])[None, :, None]
    logb = logb + cav[m:, None, None] * np.array([0.0, 1.0])[None, None, :]
    logb -= np.logaddexp.reduce(logb.reshape(m, 4), axis=1)[:, None, None]
    before, after = h > 0, marginals > 0.5
    report = BPReport(
        iterations=iterations,
        converged=bool(converged),
        max_delta=delta,
        energy_before=float(mrf.energy(before)),
        energy_after=float(mrf.energy(after)),
        violations_before=int(mrf.violations(before)),
        violations_after=int(mrf.violations(after)),
    )
    return BPResult(marginals=marginals, pairwise=np.exp(logb), report=report)


def refine(
    belief: ProbabilisticSymbolicState,
    weights: MRFWeights = MRFWeights(),
    config: BPConfig = BPConfig(),
) -> tuple[ProbabilisticSymbolicState, BPReport]:
    """The belief with BP marginals in place of the translator's probabilities."""
    mrf = build_mrf(belief, weights, config.eps)
    result = loopy_bp(mrf, config)
    return mrf.to_belief(result.marginals, belief), result.report
