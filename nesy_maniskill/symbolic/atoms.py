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


@dataclass(frozen=True)
class ObjectEstimate:
    """What perception believes about one object (never the simulator's truth)."""

    name: str
    position: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    visibility: float = 1.0  # fraction of the object's expected pixels that were seen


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
