"""The oracle for the skills benchmark: true estimates and a hand-written stacking plan.

This module may read the simulator (that is what makes it an oracle): estimates are the
objects' true poses and catalogue sizes, and the plan is recomputed from the true
symbolic state after every move, so the benchmark measures the skills alone.

The plan, per goal: first clear whatever sits on an object that must move or must
receive one (moving the top of the pile to the table), then build each goal tower
bottom-up, then clear the objects the goal wants clear.
"""

from __future__ import annotations

import numpy as np

from nesy_maniskill.symbolic.actions import TABLE
from nesy_maniskill.symbolic.atoms import GroundAtom, ObjectEstimate, Relation, SymbolicState
from nesy_maniskill.symbolic.stacks import Stacks

UPRIGHT_TILT = np.deg2rad(10.0)


def true_estimates(env) -> dict[str, ObjectEstimate]:
    """Every episode object's true pose and size as an :class:`ObjectEstimate` (oracle only).

    An upright object (tilted less than ``UPRIGHT_TILT``: YCB models rest a degree or two
    off) is given its catalogue size and its yaw. One that fell over is described by the
    upright box around it, yawed along its most horizontal axis, so that it can still be
    picked.
    """
    u = env.unwrapped
    out = {}
    for name, pose in u.object_poses().items():
        rot, p = pose[:3, :3].astype(np.float64), pose[:3, 3]
        size = np.asarray(u.object_specs[name].size, dtype=np.float64)
        if rot[2, 2] > np.cos(UPRIGHT_TILT):
            yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
        else:
            axis = rot[:, int(np.argmin(np.abs(rot[2, :2])))]  # the object's x or y, the flatter one
            yaw = float(np.arctan2(axis[1], axis[0]))
            c, s = np.cos(yaw), np.sin(yaw)
            size = np.abs(np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot) @ size
        out[name] = ObjectEstimate(name, tuple(map(float, p)), tuple(map(float, size)), yaw)
    return out


def next_move(state: SymbolicState, goal: tuple[GroundAtom, ...]) -> tuple[str, str] | None:
    """The next (object, destination) move towards ``goal``; destination may be ``TABLE``.

    None when the goal holds. Objects the goal wants clear are cleared first (building a
    tower first could bury them), then goal On atoms are built bottom-up: On(a, b) waits
    until b, and everything under b, stands where it will stay; when nothing can be built,
    the pile on the lowest object that still has to move is taken down. Whatever is moved
    out of the way goes straight to its own goal position when that is ready, else to the
    table.
    """
    stacks = Stacks.of(state)
    on = stacks.below
    goal_on = {a.args[0]: a.args[1] for a in goal if a.relation is Relation.ON}
    goal_clear = [a.args[0] for a in goal if a.relation is Relation.CLEAR]
    limit = len(state.objects)

    def placed(x: str) -> bool:
        """x stands where the goal wants it (or the goal does not care where)."""
        return x not in goal_on or on.get(x) == goal_on[x]

    def settled(x: str, depth: int = 0) -> bool:
        """x and everything under it stay where they are: a safe foundation to build on.

        Not so where x stands on an object the goal wants clear or wants something else on:
        x will have to come off it again.
        """
        if not placed(x) or depth > limit:
            return False
        if x not in on:
            return True
        below = on[x]
        if below in goal_clear or any(b == below and a != x for a, b in goal_on.items()):
            return False
        return settled(below, depth + 1)

    def ready(a: str) -> bool:
        """a's goal support is settled and free, so a can go onto it now."""
        b = goal_on.get(a)
        return b is not None and settled(b) and stacks.top_of(b) is None and b not in goal_clear

    def away(top: str) -> tuple[str, str]:
        return (top, goal_on[top]) if ready(top) and not placed(top) else (top, TABLE)

    for x in goal_clear:
        top = stacks.top_of(x)
        if top is not None:
            return away(top)

    def depth(x: str) -> int:
        d = 0
        while x in goal_on and d <= len(goal_on):
            x, d = goal_on[x], d + 1
        return d

    pending = [(a, b) for a, b in goal_on.items() if on.get(a) != b]
    for a, b in sorted(pending, key=lambda ab: depth(ab[1])):
        if not settled(b):
            continue  # b, or something under it, has yet to move
        for x in (a, b):
            top = stacks.top_of(x)
            if top is not None:
                return away(top)
        return a, b
    # Nothing can be built yet: free the lowest object under a support that must move.
    for _, b in sorted(pending, key=lambda ab: depth(ab[1])):
        x, hops = b, 0
        while placed(x) and x in on and hops <= limit:
            x, hops = on[x], hops + 1
        if not placed(x):
            top = stacks.top_of(x)
            return away(x if top is None else top)
    return None
