"""Symbols, states and uncertainty: the simulator-free core of nesy-maniskill."""

from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    Clear,
    CloseTo,
    GroundAtom,
    LeftOf,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
    Touching,
    all_ground_atoms,
)

__all__ = [
    "RELATIONS",
    "TABLE",
    "ActionKind",
    "ActionOutcome",
    "Clear",
    "CloseTo",
    "GroundAtom",
    "LeftOf",
    "ObjectEstimate",
    "On",
    "ProbabilisticSymbolicState",
    "Relation",
    "SymbolicAction",
    "SymbolicState",
    "Touching",
    "all_ground_atoms",
]
