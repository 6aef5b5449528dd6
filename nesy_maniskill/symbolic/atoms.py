"""Relations, ground atoms and (probabilistic) symbolic states.

These are the currency of the whole pipeline: perception produces a
:class:`ProbabilisticSymbolicState`, policies threshold it into a
:class:`SymbolicState`, planners search over sets of :class:`GroundAtom`.
Nothing here knows about the simulator, so every consumer can be tested on
hand-written states.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


class Relation(StrEnum):
    """The five spatial relations of the task family.

    The ground-truth definition of each lives in :mod:`nesy_maniskill.symbolic.predicates`.
    """

    ON = "On"
    LEFT_OF = "LeftOf"
    CLOSE_TO = "CloseTo"
    CLEAR = "Clear"
    TOUCHING = "Touching"

    @property
    def arity(self) -> int:
        return 1 if self is Relation.CLEAR else 2

    @property
    def symmetric(self) -> bool:
        """Symmetric relations hold for (a, b) iff they hold for (b, a)."""
        return self in (Relation.CLOSE_TO, Relation.TOUCHING)

    @classmethod
    def parse(cls, name: str) -> Relation:
        for rel in cls:
            if name.lower() in (rel.value.lower(), rel.name.lower()):
                return rel
        raise ValueError(f"unknown relation {name!r}; valid: {[r.value for r in cls]}")


RELATIONS: tuple[Relation, ...] = tuple(Relation)


@dataclass(frozen=True, order=True)
class GroundAtom:
    """A relation applied to concrete object names, e.g. ``On(o0, o1)``."""

    relation: Relation
    args: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.args) != self.relation.arity:
            raise ValueError(
                f"{self.relation.value} takes {self.relation.arity} argument(s), got {self.args}"
            )
        if self.relation.arity == 2 and self.args[0] == self.args[1]:
            raise ValueError(f"{self.relation.value} needs two distinct objects, got {self.args}")

    def __str__(self) -> str:
        return f"{self.relation.value}({', '.join(self.args)})"

    __repr__ = __str__

    def pddl_str(self) -> str:
        return f"({self.relation.value.lower()} {' '.join(self.args)})"

    @classmethod
    def parse(cls, text: str) -> GroundAtom:
        """Parse ``"On(o0, o1)"`` (the ``str`` form) back into an atom."""
        text = text.strip()
        if "(" not in text or not text.endswith(")"):
            raise ValueError(f"cannot parse atom {text!r}; expected e.g. 'On(o0, o1)'")
        name, rest = text[:-1].split("(", 1)
        args = tuple(a.strip() for a in rest.split(",") if a.strip())
        return cls(Relation.parse(name), args)


def On(a: str, b: str) -> GroundAtom:  # noqa: N802 - reads like the logic it builds
    return GroundAtom(Relation.ON, (a, b))


def LeftOf(a: str, b: str) -> GroundAtom:  # noqa: N802
    return GroundAtom(Relation.LEFT_OF, (a, b))


def CloseTo(a: str, b: str) -> GroundAtom:  # noqa: N802
    return GroundAtom(Relation.CLOSE_TO, (a, b))


def Touching(a: str, b: str) -> GroundAtom:  # noqa: N802
    return GroundAtom(Relation.TOUCHING, (a, b))


def Clear(a: str) -> GroundAtom:  # noqa: N802
    return GroundAtom(Relation.CLEAR, (a,))


def all_ground_atoms(objects: Sequence[str]) -> Iterator[GroundAtom]:
    """Every atom over ``objects``: both orders for binary relations, in a fixed order."""
    for rel in RELATIONS:
        if rel.arity == 1:
            for o in objects:
                yield GroundAtom(rel, (o,))
        else:
            for a, b in itertools.permutations(objects, 2):
                yield GroundAtom(rel, (a, b))


@dataclass(frozen=True)
class SymbolicState:
    """A closed-world set of true atoms over a fixed list of objects."""

    objects: tuple[str, ...]
    atoms: frozenset[GroundAtom]

    def __post_init__(self) -> None:
        known = set(self.objects)
        for atom in self.atoms:
            missing = [a for a in atom.args if a not in known]
            if missing:
                raise ValueError(f"{atom} names objects {missing} not in {self.objects}")

    @classmethod
    def from_atoms(cls, objects: Iterable[str], atoms: Iterable[GroundAtom]) -> SymbolicState:
        return cls(tuple(objects), frozenset(atoms))

    def __contains__(self, atom: object) -> bool:
        return atom in self.atoms

    def __iter__(self) -> Iterator[GroundAtom]:
        return iter(sorted(self.atoms))

    def __len__(self) -> int:
        return len(self.atoms)

    def holds(self, atoms: Iterable[GroundAtom]) -> bool:
        return all(a in self.atoms for a in atoms)

    def of(self, relation: Relation) -> list[GroundAtom]:
        return sorted(a for a in self.atoms if a.relation is relation)

    def __str__(self) -> str:
        return ", ".join(str(a) for a in self) or "(empty)"


Covariance = tuple[tuple[float, float, float, float], ...]
"""A 4x4 covariance over an estimate's (x, y, z, yaw), as a tuple of rows (frozen, hashable)."""

POSE_AXES: tuple[str, ...] = ("x", "y", "z", "yaw")
CHI2_95_3D = 7.814727903251178
"""The 95 % quantile of the chi-square distribution with 3 degrees of freedom: a position
lies inside a Gaussian's 95 % region where its squared Mahalanobis distance is below it."""
EXACT_STD = 1e-6
"""The std (m) a zero covariance is read with in the region test: exact to a micrometre
(a point estimate has no region; the truth it came from lies inside)."""


def pose_covariance(cov: object) -> Covariance:
    """``cov`` (any 4x4 array-like over (x, y, z, yaw)) as a :data:`Covariance`: finite,
    symmetrised, with non-negative variances."""
    arr = np.asarray(cov, dtype=np.float64)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise ValueError(f"a pose covariance is a finite 4x4 array over {POSE_AXES}, got shape {arr.shape}")
    arr = 0.5 * (arr + arr.T)
    if np.any(np.diag(arr) < 0):
        raise ValueError(f"a pose covariance needs variances >= 0, got {np.diag(arr)}")
    return tuple(tuple(float(v) for v in row) for row in arr)  # type: ignore[return-value]


def wrap_angle(angle: float, period: float = 2 * np.pi) -> float:
    """``angle`` modulo ``period``, in [-period/2, period/2): a turn by default, pi for a
    box's yaw (the same box a half turn on), 0 for a shape without yaw (a cylinder: 0)."""
    if period <= 0:
        return 0.0
    return float((angle + period / 2) % period - period / 2)


def diagonal_covariance(std_x: float, std_y: float, std_z: float, std_yaw: float) -> Covariance:
    """Independent errors of the stated stds (m, m, m, rad)."""
    return pose_covariance(np.diag(np.square([std_x, std_y, std_z, std_yaw])))


@dataclass(frozen=True)
class ObjectEstimate:
    """What perception believes about one object (never the simulator's truth).

    ``size`` is the box's full extents along its own axes, turned by ``yaw`` about the
    world's up axis; a box is the same turned by half a turn, so ``yaw`` means the same
    modulo pi (a shape with no yaw, a cylinder, carries an uninformative yaw variance).
    ``covariance`` is the 4x4 covariance of the error of (x, y, z, yaw) (yaw's modulo pi,
    the box symmetry); ``None`` means the translator states none (unknown, not zero: the
    ``oracle``'s exact estimate has the zero matrix). Any 4x4 array-like is accepted and
    stored as a :data:`Covariance` (tuple rows), so estimates stay frozen and hashable.
    """

    name: str
    position: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    visibility: float = 1.0  # fraction of the object's expected pixels that were seen
    covariance: Covariance | None = None

    def __post_init__(self) -> None:
        if self.covariance is not None:
            object.__setattr__(self, "covariance", pose_covariance(self.covariance))

    @property
    def covariance_matrix(self) -> np.ndarray | None:
        """The covariance as a (4, 4) array (a copy), None where unknown."""
        return None if self.covariance is None else np.array(self.covariance)

    @property
    def position_std(self) -> tuple[float, float, float] | None:
        """The stds of x, y and z (m), None where the covariance is unknown."""
        if self.covariance is None:
            return None
        return tuple(float(np.sqrt(self.covariance[k][k])) for k in range(3))  # type: ignore[return-value]

    def position_mahalanobis2(self, point: Sequence[float]) -> float | None:
        """The squared Mahalanobis distance of ``point`` from the estimated position
        (variances floored at :data:`EXACT_STD` squared), None where the covariance is unknown."""
        if self.covariance is None:
            return None
        cov = np.array(self.covariance)[:3, :3] + EXACT_STD**2 * np.eye(3)
        d = np.asarray(point, dtype=np.float64) - np.asarray(self.position, dtype=np.float64)
        return float(d @ np.linalg.solve(cov, d))

    def within_95(self, point: Sequence[float]) -> bool | None:
        """Whether ``point`` lies inside the estimate's 95 % position region (an
        ellipsoid over x, y, z), None where the covariance is unknown."""
        d2 = self.position_mahalanobis2(point)
        return None if d2 is None else d2 <= CHI2_95_3D


@dataclass(frozen=True)
class ProbabilisticSymbolicState:
    """A probability of truth for every ground atom over ``objects``.

    Probabilities are stored densely per relation: ``probs[Clear]`` has shape ``(N,)``
    and every binary relation ``(N, N)`` with row = first argument. The diagonal of
    binary arrays is meaningless and kept at 0. Dense arrays make the MRF, the
    thresholds and the calibration vectorised instead of per-atom loops.
    """

    objects: tuple[str, ...]
    probs: Mapping[Relation, np.ndarray]
    estimates: Mapping[str, ObjectEstimate] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.objects)
        for rel in RELATIONS:
            if rel not in self.probs:
                raise ValueError(f"missing probabilities for {rel.value}")
            arr = np.asarray(self.probs[rel], dtype=np.float64)
            want = (n,) if rel.arity == 1 else (n, n)
            if arr.shape != want:
                raise ValueError(f"{rel.value} probabilities have shape {arr.shape}, want {want}")
            if np.any(~np.isfinite(arr)) or arr.min(initial=0) < 0 or arr.max(initial=0) > 1:
                raise ValueError(f"{rel.value} probabilities must be finite and in [0, 1]")
        object.__setattr__(self, "_index", {o: i for i, o in enumerate(self.objects)})

    # ------------------------------------------------------------------ building
    @classmethod
    def from_state(
        cls,
        state: SymbolicState,
        p_true: float = 1.0,
        p_false: float = 0.0,
        estimates: Mapping[str, ObjectEstimate] | None = None,
    ) -> ProbabilisticSymbolicState:
        """A belief that puts ``p_true`` on every atom of ``state`` and ``p_false`` elsewhere."""
        n = len(state.objects)
        idx = {o: i for i, o in enumerate(state.objects)}
        probs: dict[Relation, np.ndarray] = {}
        for rel in RELATIONS:
            shape = (n,) if rel.arity == 1 else (n, n)
            arr = np.full(shape, p_false)
            if rel.arity == 2:
                np.fill_diagonal(arr, 0.0)
            probs[rel] = arr
        for atom in state.atoms:
            probs[atom.relation][tuple(idx[a] for a in atom.args)] = p_true
        return cls(state.objects, probs, dict(estimates or {}))

    def with_probs(self, probs: Mapping[Relation, np.ndarray]) -> ProbabilisticSymbolicState:
        return ProbabilisticSymbolicState(self.objects, dict(probs), self.estimates)

    # ------------------------------------------------------------------ queries
    def index(self, name: str) -> int:
        try:
            return self._index[name]  # type: ignore[attr-defined]
        except KeyError:
            raise KeyError(f"unknown object {name!r}; known: {self.objects}") from None

    def prob(self, atom: GroundAtom) -> float:
        return float(self.probs[atom.relation][tuple(self.index(a) for a in atom.args)])

    def __getitem__(self, atom: GroundAtom) -> float:
        return self.prob(atom)

    def items(self) -> Iterator[tuple[GroundAtom, float]]:
        for atom in all_ground_atoms(self.objects):
            yield atom, self.prob(atom)

    def atom_uncertainty(self) -> dict[Relation, np.ndarray]:
        """u = 1 - max(p, 1 - p) per atom (0 = certain, 0.5 = coin flip)."""
        return {rel: 1.0 - np.maximum(p, 1.0 - p) for rel, p in self.probs.items()}

    def uncertain(self, tau: float = 0.7) -> list[GroundAtom]:
        """Atoms whose probability lies in ``[1 - tau, tau]``: neither believed nor disbelieved."""
        _check_tau(tau)
        return [a for a, p in self.items() if 1.0 - tau <= p <= tau]

    def certain_true(self, tau: float = 0.7) -> list[GroundAtom]:
        _check_tau(tau)
        return [a for a, p in self.items() if p > tau]

    def threshold(self, thresholds: float | Mapping[Relation, float] = 0.5) -> SymbolicState:
        """The deterministic state of atoms above their (per-relation) threshold."""
        if isinstance(thresholds, Mapping):
            th = {rel: float(thresholds.get(rel, 0.5)) for rel in RELATIONS}
        else:
            th = {rel: float(thresholds) for rel in RELATIONS}
        atoms = [a for a, p in self.items() if p > th[a.relation]]
        return SymbolicState.from_atoms(self.objects, atoms)

    def __str__(self) -> str:
        lines = [f"{a}: {p:.2f}" for a, p in self.items() if p >= 0.05]
        return "\n".join(lines) or "(all atoms below 0.05)"


def uninformative_probs(n: int) -> dict[Relation, np.ndarray]:
    """Belief arrays over ``n`` objects that say nothing: 0.5 for every atom (what a
    translator reports about an object it did not see), 0 on the diagonal (no object
    stands in a relation to itself). Translators start from these and fill in what they saw."""
    return {rel: np.full(n, 0.5) if rel.arity == 1 else np.where(np.eye(n, dtype=bool), 0.0, 0.5)
            for rel in RELATIONS}


def _check_tau(tau: float) -> None:
    if not 0.5 <= tau <= 1.0:
        raise ValueError(f"tau must lie in [0.5, 1.0], got {tau}")
