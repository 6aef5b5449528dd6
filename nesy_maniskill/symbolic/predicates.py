"""Ground-truth definitions of the five relations, from object boxes and contacts.

The simulator supplies, per object, its world-frame axis-aligned bounding box (AABB)
and, per pair, whether PhysX reports a contact. Everything below is a pure function of
those arrays, so the same definitions label simulated scenes, hand-built test scenes
and perception's estimates alike.

Definitions (frame: the robot base frame, +x away from the robot, +y to its left, +z up;
the table top is z = 0):

* ``Touching(a, b)``: the physics engine's narrow phase finds a contact point between a
  and b with separation below ``TOUCH_GAP`` (5 mm), i.e. their real shapes (meshes,
  cylinders) touch or nearly do. Without a contact matrix, the boxes' gap stands in.
  Symmetric.
* ``On(a, b)``: a rests on b: ``Touching(a, b)``; a's bottom is within ``ON_Z_TOL``
  (2 cm) of b's top, and a's centre is higher than b's top; and a's footprint overlaps
  b's footprint in xy. Stacks are read bottom-up, so ``On`` is not transitive.
* ``Clear(a)``: no object is ``On`` a.
* ``LeftOf(a, b)``: a's centre lies more than ``LEFT_MARGIN`` (2 cm) further along +y
  than b's centre (the robot's left), for objects that are not stacked on each other.
* ``CloseTo(a, b)``: the xy distance between the centres is below ``CLOSE_DIST``
  (15 cm) and a != b. Symmetric.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from nesy_maniskill.symbolic.atoms import GroundAtom, Relation, SymbolicState

TOUCH_GAP = 0.005
ON_Z_TOL = 0.02
LEFT_MARGIN = 0.02
CLOSE_DIST = 0.15


def aabb_gaps(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Euclidean gap between every pair of AABBs, shape (N, N); 0 where they overlap."""
    sep = np.maximum(0.0, np.maximum(lo[:, None, :] - hi[None, :, :], lo[None, :, :] - hi[:, None, :]))
    return np.linalg.norm(sep, axis=-1)


def relation_matrices(
    lo: np.ndarray,
    hi: np.ndarray,
    contacts: np.ndarray | None = None,
) -> dict[Relation, np.ndarray]:
    """Boolean truth arrays per relation (``(N,)`` for Clear, ``(N, N)`` otherwise).

    ``lo`` and ``hi`` are the (N, 3) world AABB corners; ``contacts`` an optional (N, N)
    boolean matrix of physical contacts (the simulator's); without it a small geometric
    gap stands in for contact.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    n = len(lo)
    eye = np.eye(n, dtype=bool)
    if contacts is None:
        touching = aabb_gaps(lo, hi) < TOUCH_GAP
    else:
        touching = np.asarray(contacts, dtype=bool)
        touching = touching | touching.T
    touching &= ~eye

    center = (lo + hi) / 2.0
    bottom, top = lo[:, 2], hi[:, 2]
    z_ok = (np.abs(bottom[:, None] - top[None, :]) < ON_Z_TOL) & (center[:, None, 2] > top[None, :])
    xy_overlap = np.all(
        (lo[:, None, :2] < hi[None, :, :2]) & (lo[None, :, :2] < hi[:, None, :2]), axis=-1
    )
    on = touching & z_ok & xy_overlap & ~eye

    clear = ~on.any(axis=0)
    dy = center[:, None, 1] - center[None, :, 1]
    stacked = on | on.T
    left_of = (dy > LEFT_MARGIN) & ~stacked & ~eye
    dxy = np.linalg.norm(center[:, None, :2] - center[None, :, :2], axis=-1)
    close_to = (dxy < CLOSE_DIST) & ~eye
    return {
        Relation.ON: on,
        Relation.LEFT_OF: left_of,
        Relation.CLOSE_TO: close_to,
        Relation.CLEAR: clear,
        Relation.TOUCHING: touching,
    }


def state_from_matrices(objects: Sequence[str], truth: dict[Relation, np.ndarray]) -> SymbolicState:
    """Turn boolean relation arrays into the set of true atoms."""
    atoms: list[GroundAtom] = []
    for rel, arr in truth.items():
        if rel.arity == 1:
            atoms += [GroundAtom(rel, (objects[i],)) for i in np.flatnonzero(arr)]
        else:
            atoms += [GroundAtom(rel, (objects[i], objects[j])) for i, j in zip(*np.nonzero(arr), strict=True)]
    return SymbolicState.from_atoms(objects, atoms)


def ground_truth_state(
    objects: Sequence[str],
    lo: np.ndarray,
    hi: np.ndarray,
    contacts: np.ndarray | None = None,
) -> SymbolicState:
    """Every true atom over ``objects`` under the module's definitions."""
    return state_from_matrices(objects, relation_matrices(lo, hi, contacts))
