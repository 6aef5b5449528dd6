"""A deterministic RRTConnect in joint space: two trees, a seeded stream, a budget in samples.

Why not OMPL's RRTConnect through mplib 0.1.1: its budget is wall-clock seconds and its
random stream is seeded from the clock, and mplib exposes neither, so the same episode
could plan another path, or none, depending on how loaded the machine was. Here the
budget counts samples and the stream is a numpy ``Generator`` the caller derives from the
episode seed: the same call gives the same path on any machine, however busy.

The planner knows nothing of robots: collision checking is the caller's (a predicate on
one configuration, here mplib's own check of the planning world), and edges are checked
at a fixed joint resolution. The start tree grows from the start, the goal tree from every
goal at once (several inverse-kinematics solutions of one pose), and the found path is
shortened by a counted number of seeded shortcuts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

Valid = Callable[[np.ndarray], bool]


@dataclass(frozen=True)
class RRTSettings:
    """The planner's fixed step sizes and smoothing effort."""

    step: float = 0.3  # the longest extension of a tree (rad, Euclidean over the joints)
    # an edge is checked wherever its largest joint has moved this far (rad): at 0.03, 3 of 40
    # Panda paths among random boxes passed within the planning margin of one; at 0.015 none did
    resolution: float = 0.015
    shortcuts: int = 40  # shortcut attempts on a found path

    def __post_init__(self) -> None:
        if self.step <= 0 or self.resolution <= 0 or self.shortcuts < 0:
            raise ValueError(f"step and resolution must be positive and shortcuts non-negative: {self}")


@dataclass(frozen=True)
class RRTResult:
    """A path (one row per waypoint, the start first, a goal last) or ``None``, and the work spent."""

    path: np.ndarray | None
    samples: int  # random samples drawn
    checks: int  # configurations collision-checked


class _Checker:
    """The caller's predicate, counted, and edges checked at a fixed resolution."""

    def __init__(self, valid: Valid, resolution: float) -> None:
        self._valid, self.resolution, self.checks = valid, resolution, 0

    def free(self, q: np.ndarray) -> bool:
        self.checks += 1
        return bool(self._valid(q))

    def edge(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight joint-space segment from ``a`` (known free) to ``b`` is free.

        The far end first, then coarse to fine (halves, quarters, ...): a blocked edge is
        usually found after a few checks instead of after all the free ones before it.
        """
        n = int(np.ceil(np.max(np.abs(b - a)) / self.resolution - 1e-9)) if len(a) else 0
        order = [n, *sorted(range(1, n), key=lambda k: (-(k & -k), k))] if n else []
        return all(self.free(a + (b - a) * (k / n)) for k in order)


class _Tree:
    """Nodes (rows of a growing array) and their parents; roots have parent -1."""

    def __init__(self, roots: Sequence[np.ndarray]) -> None:
        self.nodes = np.array(roots, dtype=np.float64)
        self.size = len(self.nodes)
        self.parents = [-1] * self.size

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.sum((self.nodes[: self.size] - q) ** 2, axis=1)))

    def add(self, q: np.ndarray, parent: int) -> int:
        if self.size == len(self.nodes):
            self.nodes = np.concatenate([self.nodes, np.empty_like(self.nodes)])
        self.nodes[self.size] = q
        self.parents.append(parent)
        self.size += 1
        return self.size - 1

    def branch(self, i: int) -> list[np.ndarray]:
        """The nodes from ``i`` back to its root."""
        out = []
        while i >= 0:
            out.append(self.nodes[i].copy())
            i = self.parents[i]
        return out


def _extend(tree: _Tree, target: np.ndarray, check: _Checker, step: float) -> tuple[int, bool] | None:
    """One step of ``tree`` towards ``target``: the new node and whether it is ``target``."""
    i = tree.nearest(target)
    near = tree.nodes[i]
    d = target - near
    dist = float(np.linalg.norm(d))
    reached = dist <= step
    new = target.copy() if reached else near + d * (step / dist)
    if not check.edge(near, new):
        return None
    return tree.add(new, i), reached


def _connect(tree: _Tree, target: np.ndarray, check: _Checker, step: float) -> int | None:
    """Extend ``tree`` towards ``target`` until it gets there (the node) or is stopped (``None``)."""
    while True:
        res = _extend(tree, target, check, step)
        if res is None:
            return None
        if res[1]:
            return res[0]


def rrt_connect(
    start: np.ndarray, goals: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray,
    valid: Valid, rng: np.random.Generator, max_samples: int, settings: RRTSettings = RRTSettings(),
) -> RRTResult:
    """A free path from ``start`` to any of ``goals`` (all assumed free) within the box
    [``lower``, ``upper``], drawing at most ``max_samples`` uniform samples from ``rng``.

    A goal the start sees directly is taken at once. Otherwise each sample extends one
    tree by a step and the other tries to connect to the new node; the trees swap roles
    after every sample (Kuffner and LaValle's RRT-Connect). The path is then shortcut.
    """
    start = np.asarray(start, dtype=np.float64)
    goals = [np.asarray(g, dtype=np.float64) for g in goals]
    check = _Checker(valid, settings.resolution)
    if not goals:
        return RRTResult(None, 0, 0)
    for g in goals:
        if check.edge(start, g):
            return RRTResult(np.stack([start, g]), 0, check.checks)
    trees = (_Tree([start]), _Tree(goals))  # (the start's, the goals')
    grow = 0  # which tree extends towards the next sample
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    for s in range(1, max_samples + 1):
        q = rng.uniform(lower, upper)
        a, b = trees[grow], trees[1 - grow]
        res = _extend(a, q, check, settings.step)
        if res is not None:
            met = _connect(b, a.nodes[res[0]], check, settings.step)
            if met is not None:
                ends = (res[0], met) if grow == 0 else (met, res[0])
                path = trees[0].branch(ends[0])[::-1] + trees[1].branch(ends[1])[1:]
                return RRTResult(_shortcut(np.stack(path), check, rng, settings.shortcuts), s, check.checks)
        grow = 1 - grow
    return RRTResult(None, max_samples, check.checks)


def _shortcut(path: np.ndarray, check: _Checker, rng: np.random.Generator, tries: int) -> np.ndarray:
    """``path`` with the waypoints between two that see each other dropped, ``tries`` random
    pairs. (Shortcuts between points anywhere on the edges, as OMPL's, shortened the paths of
    80 random Panda and UR5 problems by under 4 % for twice the time.)"""
    rows = list(path)
    for _ in range(tries):
        if len(rows) < 3:
            break
        i, j = sorted(int(x) for x in rng.choice(len(rows), size=2, replace=False))
        if j - i >= 2 and check.edge(rows[i], rows[j]):
            rows = rows[: i + 1] + rows[j:]
    return np.stack(rows)
