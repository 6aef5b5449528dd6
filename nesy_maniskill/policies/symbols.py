"""From a belief to the deterministic state a planner can use.

The planner needs a physically consistent blocks-world state: every object on at most
one support, every support carrying at most one object, no cycles. Thresholding the
belief's On probabilities can violate all three, so :func:`certain_stacking_state`
keeps the most probable On atoms greedily and drops whatever contradicts them.
"""

from __future__ import annotations

import numpy as np

from nesy_maniskill.symbolic.atoms import (
    GroundAtom,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.stacks import Stacks


def certain_stacking_state(
    belief: ProbabilisticSymbolicState, threshold: float, holding: str | None = None
) -> SymbolicState:
    """On atoms with ``p > threshold``, made consistent, most probable first.

    Atoms about the held object are dropped (it stands on nothing). Clear is left to the
    planner, which derives it from On.
    """
    objs = belief.objects
    p = np.asarray(belief.probs[Relation.ON])
    cand = [(p[i, j], i, j) for i, j in zip(*np.nonzero(p > threshold), strict=True) if i != j]
    cand.sort(reverse=True)
    stacks: Stacks[int] = Stacks()
    held = objs.index(holding) if holding is not None else -1
    for _, i, j in cand:
        if held in (i, j) or i in stacks.below or j in stacks.above or stacks.reaches(j, i):
            continue
        stacks.put(i, j)
    atoms = [GroundAtom(Relation.ON, (objs[i], objs[j])) for i, j in stacks.below.items()]
    return SymbolicState.from_atoms(objs, atoms)
