"""Where an object the perception has lost could be: the search a policy runs before it gives up.

The skills need an estimate of every object an action moves the arm to, so no view can
be aimed at an object the perception has not located (:func:`~nesy_maniskill.policies.base.
unlocated`). What can be aimed at are the located objects that could hide it: one believed
on or under it, a neighbour of the place it was last seen (behind which it may stand, or
beside which it may have fallen), any object at all when it was never seen. A closer look
at one of them may show the lost object in the wrist view; where a look cannot see past
(a neighbour taller than the lost object, standing free on the table) a push moves the
neighbour off the scene camera's line of sight. :func:`search_plan` orders these actions
deterministically (same belief, same order), so a policy that takes them one by one and
never repeats one runs a bounded search, and can say it was exhausted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nesy_maniskill.symbolic.actions import ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import ObjectEstimate, ProbabilisticSymbolicState, Relation

NEAR_M = 0.15
"""How far (horizontally, m) from where a lost object was last seen a neighbour may hide
it or it may have fallen: a body length or two of the benchmark's objects (5-10 cm)."""


@dataclass(frozen=True)
class LastSeen:
    """What the policy last knew of an object while it was located: its estimate, and the
    objects believed (p > 0.5) on or under it then."""

    estimate: ObjectEstimate
    stacked_with: frozenset[str] = frozenset()

    @classmethod
    def of(cls, belief: ProbabilisticSymbolicState, name: str) -> LastSeen:
        on = np.asarray(belief.probs[Relation.ON])
        i = belief.index(name)
        stacked = {o for j, o in enumerate(belief.objects) if j != i and max(on[i, j], on[j, i]) > 0.5}
        return cls(belief.estimates[name], frozenset(stacked))


def _top(e: ObjectEstimate) -> float:
    return e.position[2] + e.size[2] / 2


def _distance(a: ObjectEstimate, xy: tuple[float, float]) -> float:
    return float(np.hypot(a.position[0] - xy[0], a.position[1] - xy[1]))


def search_plan(
    belief: ProbabilisticSymbolicState,
    lost: str,
    last: LastSeen | None,
    holding: str | None = None,
    unpushable: frozenset[str] = frozenset(),
) -> tuple[SymbolicAction, ...]:
    """The information actions that search for ``lost``, in the order to take them.

    1. closer looks at the objects that could hide it: those stacked with it (now, or
       when it was last seen), then its last position's neighbours within :data:`NEAR_M`,
       nearest first; when it was never seen, every located object, tallest first;
    2. pushes of those neighbours a look cannot see past (taller than ``lost`` was; any,
       when it was never seen) that stand free on the table and are not ``unpushable``
       (e.g. the goal's objects), each off the line of sight to the located object
       nearest where ``lost`` was (nearest the pushed one, when it was never seen); none
       while the hand holds an object (the skills refuse a push then);
    3. closer looks at the other located objects, nearest its last position first.

    The held object is never a target. Ties go by name, so the order is a function of
    the belief (and what was last seen) alone.
    """
    located = {o: e for o, e in belief.estimates.items() if o not in (lost, holding)}
    on = np.asarray(belief.probs[Relation.ON])
    i = belief.index(lost)
    stacked = {o for o in located if max(on[i, belief.index(o)], on[belief.index(o), i]) > 0.5}
    if last is None:
        near = sorted((o for o in located if o not in stacked), key=lambda o: (-_top(located[o]), o))
        rest: list[str] = []
        blocking = near
    else:
        stacked |= last.stacked_with & set(located)
        xy = (last.estimate.position[0], last.estimate.position[1])
        by_distance = sorted(located, key=lambda o: (_distance(located[o], xy), o))
        near = [o for o in by_distance if o not in stacked and _distance(located[o], xy) <= NEAR_M]
        rest = [o for o in by_distance if o not in stacked and o not in near]
        blocking = [o for o in near if _top(located[o]) > _top(last.estimate)]
    others_on = np.delete(np.delete(on, i, axis=0), i, axis=1)  # what is known of the lost one is 0.5
    index = [o for o in belief.objects if o != lost]
    pushes = []
    for o in blocking if holding is None else ():  # the fingers push closed: a full hand cannot
        j = index.index(o)
        if o in unpushable or others_on[:, j].max(initial=0) >= 0.5 or others_on[j].max(initial=0) >= 0.5:
            continue  # a goal object, or one in a stack: a push would undo or topple it
        anchor = located[o] if last is None else last.estimate
        xy = (anchor.position[0], anchor.position[1])
        others = sorted((x for x in located if x != o), key=lambda x: (_distance(located[x], xy), x))
        if others:
            pushes.append(SymbolicAction(ActionKind.PUSH_OBSTACLE, (o, others[0])))
    looks = [SymbolicAction(ActionKind.LOOK_CLOSER, (o,)) for o in (*sorted(stacked), *near)]
    return (*looks, *pushes, *(SymbolicAction(ActionKind.LOOK_CLOSER, (o,)) for o in rest))
