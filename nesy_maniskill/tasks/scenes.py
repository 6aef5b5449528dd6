"""Sampling of scenes and goals, as pure functions of a numpy RNG.

A scene is a set of objects from the catalogue laid out on the table: most stand on
the table, some are already stacked (only pickable objects ever start on top, so every
scene can be taken apart), and the layout is random so that objects hide each other
from the scene camera. The goal comes from a *template* such as ``"On(A,B), On(B,C)"``
whose variables are bound to distinct objects so that the goal is physically feasible:
every object the goal moves can be picked, supports are larger than what goes on
them, and the goal does not already hold at reset.

Keeping this free of the simulator makes sampling testable and lets benchmarks and
datasets reuse it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nesy_maniskill.symbolic.atoms import GroundAtom, Relation
from nesy_maniskill.tasks.objects import CATALOGUE, ObjectSpec

MIN_OBJECTS, MAX_OBJECTS = 3, 10
TABLE_REGION = ((-0.22, 0.15), (-0.30, 0.30))
"""x and y bounds (m, world frame; the robot base stands at x = -0.615) for object centres."""
LAYOUT_MARGIN = 0.015
"""Free space kept around the footprint of every tower (m); two towers stand at least twice this apart."""
GRASP_MARGIN = 0.035
"""Free space kept around a tower that holds a graspable object (m): room for an open parallel
gripper's fingers (about 2 cm thick, opening ~1 cm wider than the object) beside its short
sides. With :data:`LAYOUT_MARGIN` alone the hand had no room in ~60 % of the failed Deep
Stack grasps of the skills benchmark."""
TALL_MARGIN = 0.03
"""Free space kept around a tower at least :data:`TALL_HEIGHT` high (m). A gripper's palm is
much wider than its opening (the Panda hand spans 20 cm) and hangs level with the top of
what it grasps, so beside a taller neighbour it needs more room than the fingers do."""
TALL_HEIGHT = 0.08


@dataclass(frozen=True)
class GoalTemplate:
    """A conjunction of On / Clear atoms over variables, e.g. ``On(A,B), On(B,C)``."""

    atoms: tuple[GroundAtom, ...]
    text: str

    @classmethod
    def parse(cls, text: str) -> GoalTemplate:
        parts, depth, cur = [], 0, ""
        for ch in text:
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
                continue
            depth += ch == "("
            depth -= ch == ")"
            cur += ch
        parts.append(cur)
        atoms = tuple(GroundAtom.parse(p) for p in parts if p.strip())
        if not atoms:
            raise ValueError(f"goal template {text!r} has no atoms")
        bad = [a for a in atoms if a.relation not in (Relation.ON, Relation.CLEAR)]
        if bad:
            raise ValueError(f"goal templates may use On and Clear only, got {bad}")
        return cls(atoms, text)

    @property
    def variables(self) -> tuple[str, ...]:
        seen: dict[str, None] = {}
        for a in self.atoms:
            for v in a.args:
                seen.setdefault(v, None)
        return tuple(seen)

    @property
    def movers(self) -> set[str]:
        return {a.args[0] for a in self.atoms if a.relation is Relation.ON}

    @property
    def supports(self) -> dict[str, str]:
        return {a.args[0]: a.args[1] for a in self.atoms if a.relation is Relation.ON}

    @property
    def cleared(self) -> set[str]:
        return {a.args[0] for a in self.atoms if a.relation is Relation.CLEAR}


@dataclass(frozen=True)
class PlacedObject:
    name: str
    spec: ObjectSpec
    position: tuple[float, float, float]  # box centre, world frame
    yaw: float
    support: str | None  # the object it starts on, None for the table


@dataclass(frozen=True)
class SceneLayout:
    objects: tuple[PlacedObject, ...]
    goal: tuple[GroundAtom, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def by_name(self, name: str) -> PlacedObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(name)


def check_num_objects(num_objects: int | Sequence[int]) -> tuple[int, int]:
    """Validate ``num_objects`` (an int or a (low, high) range) and return the range."""
    if isinstance(num_objects, int | np.integer):
        lo = hi = int(num_objects)
    else:
        try:
            lo, hi = (int(v) for v in num_objects)
        except (TypeError, ValueError):
            raise ValueError(f"num_objects must be an int or a (low, high) pair, got {num_objects!r}") from None
    if not MIN_OBJECTS <= lo <= hi <= MAX_OBJECTS:
        raise ValueError(
            f"num_objects={num_objects!r} is outside the valid range: "
            f"an int or (low, high) with {MIN_OBJECTS} <= low <= high <= {MAX_OBJECTS}"
        )
    return lo, hi


def _bind_goal(rng: np.random.Generator, template: GoalTemplate, specs: list[ObjectSpec]) -> dict[str, int] | None:
    """Bind template variables to distinct object indices satisfying feasibility, or None."""
    variables = template.variables
    if len(variables) > len(specs):
        return None
    supports = template.supports
    for _ in range(200):
        pick = rng.permutation(len(specs))[: len(variables)]
        bind = dict(zip(variables, (int(i) for i in pick), strict=True))
        ok = all(specs[bind[m]].graspable for m in template.movers) and all(
            specs[bind[top]].fits_on(specs[bind[base]]) for top, base in supports.items()
        )
        if ok:
            return bind
    return None


def rect_corners(cx, cy, sx, sy, yaw) -> np.ndarray:
    """Corners (..., 4, 2) of rectangles of sides (sx, sy) centred at (cx, cy), turned by yaw."""
    cx, cy, sx, sy, yaw = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (cx, cy, sx, sy, yaw)))
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    lx = np.array([1.0, -1.0, -1.0, 1.0]) * sx[..., None] / 2.0
    ly = np.array([1.0, 1.0, -1.0, -1.0]) * sy[..., None] / 2.0
    return np.stack([cx[..., None] + c * lx - s * ly, cy[..., None] + s * lx + c * ly], axis=-1)


def rects_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test between rectangles ``a`` (K, 4, 2) and ``b`` (M, 4, 2): (K, M) bool."""
    a, b = np.atleast_3d(a).reshape(-1, 4, 2), np.atleast_3d(b).reshape(-1, 4, 2)

    def normals(r: np.ndarray) -> np.ndarray:  # two edge normals per rectangle: (n, 2, 2)
        e = np.stack([r[:, 1] - r[:, 0], r[:, 2] - r[:, 1]], axis=1)
        return np.stack([-e[..., 1], e[..., 0]], axis=-1)

    axes = np.concatenate(
        [np.broadcast_to(normals(a)[:, None], (len(a), len(b), 2, 2)),
         np.broadcast_to(normals(b)[None], (len(a), len(b), 2, 2))], axis=2
    )  # (K, M, 4, 2)
    pa = np.einsum("kcd,kmad->kmac", a, axes)
    pb = np.einsum("mcd,kmad->kmac", b, axes)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~separated.any(-1)


def _choose_stacks(
    rng: np.random.Generator,
    specs: list[ObjectSpec],
    template: GoalTemplate,
    bind: dict[str, int],
    prestack_prob: float,
) -> dict[int, int]:
    """Which object starts on which (top -> support), respecting feasibility and the goal."""
    on: dict[int, int] = {}
    goal_pairs = {(bind[t], bind[b]) for t, b in template.supports.items()}

    def can_stack(top: int, base: int) -> bool:
        return (
            top != base
            and specs[top].graspable
            and specs[top].fits_on(specs[base])
            and top not in on
            and base not in on.values()  # one object per support
            and top not in on.values()  # towers of two: the top carries nothing
            and base not in on
            and (top, base) not in goal_pairs  # the goal must not hold already
        )

    # Clear(X) goals need X covered at reset.
    for var in template.cleared:
        base = bind[var]
        tops = [t for t in rng.permutation(len(specs)) if can_stack(int(t), base)]
        if not tops:
            raise _Infeasible
        on[int(tops[0])] = base
    # Distractor stacks, so that "already stacked" scenes are common.
    n_extra = int(rng.binomial(2, prestack_prob))
    for _ in range(n_extra):
        pairs = [(t, b) for t in range(len(specs)) for b in range(len(specs)) if can_stack(t, b)]
        if not pairs:
            break
        t, b = pairs[int(rng.integers(len(pairs)))]
        on[t] = b
    return on


class _Infeasible(Exception):
    pass


def sample_scene(
    rng: np.random.Generator,
    num_objects: int | Sequence[int],
    template: GoalTemplate,
    prestack_prob: float = 0.5,
    catalogue: Sequence[ObjectSpec] = CATALOGUE,
    max_tries: int = 200,
) -> SceneLayout:
    """Sample objects, a layout and a feasible goal; deterministic for a given RNG state."""
    lo, hi = check_num_objects(num_objects)
    if hi > len(catalogue):
        raise ValueError(f"num_objects up to {hi} needs {hi} distinct models, catalogue has {len(catalogue)}")
    for _ in range(max_tries):
        n = int(rng.integers(lo, hi + 1))
        n = max(n, len(template.variables))
        chosen = rng.choice(len(catalogue), size=n, replace=False)
        specs = [catalogue[int(i)] for i in chosen]
        bind = _bind_goal(rng, template, specs)
        if bind is None:
            continue
        try:
            on = _choose_stacks(rng, specs, template, bind, prestack_prob)
        except _Infeasible:
            continue
        placed = _lay_out(rng, specs, on)
        if placed is None:
            continue
        names = [f"o{i}" for i in range(n)]
        goal = tuple(
            GroundAtom(a.relation, tuple(names[bind[v]] for v in a.args)) for a in template.atoms
        )
        objects = tuple(
            PlacedObject(names[i], specs[i], placed[i][0], placed[i][1], names[on[i]] if i in on else None)
            for i in range(n)
        )
        return SceneLayout(objects, goal)
    raise RuntimeError(
        f"could not sample a feasible scene for goal {template.text!r} with num_objects={num_objects!r} "
        f"in {max_tries} tries"
    )


def _lay_out(
    rng: np.random.Generator, specs: list[ObjectSpec], on: dict[int, int]
) -> dict[int, tuple[tuple[float, float, float], float]] | None:
    """Place tower bases without overlap, then tops on their supports.

    Towers get the extra room of :data:`GRASP_MARGIN` and :data:`TALL_MARGIN`; where the
    table is too crowded for that (nine or ten objects), the extra room shrinks to half,
    then to none, before the scene is given up.
    """
    for extra in (1.0, 0.5, 0.0):
        bases = _lay_out_bases(rng, specs, on, extra)
        if bases is not None:
            break
    else:
        return None
    placed = dict(bases)
    for top, base in on.items():
        (bx, by, bz), byaw = placed[base]
        top_z = bz + specs[base].size[2] / 2.0
        jitter = rng.uniform(-0.008, 0.008, size=2)
        yaw = byaw + float(rng.uniform(-0.3, 0.3))
        placed[top] = ((bx + float(jitter[0]), by + float(jitter[1]), top_z + specs[top].size[2] / 2.0 + 0.002), yaw)
    return placed


def _lay_out_bases(
    rng: np.random.Generator, specs: list[ObjectSpec], on: dict[int, int], extra: float
) -> dict[int, tuple[tuple[float, float, float], float]] | None:
    """Random non-overlapping poses of the tower bases, ``extra`` scaling the added margins."""
    (x0, x1), (y0, y1) = TABLE_REGION
    bases = [i for i in range(len(specs)) if i not in on]

    def root(i: int) -> int:
        while i in on:
            i = on[i]
        return i

    grasped_here = {root(i) for i in range(len(specs)) if specs[i].graspable}
    height = {i: 0.0 for i in bases}
    for i in range(len(specs)):
        height[root(i)] += specs[i].size[2]
    # Big footprints first: they are the hardest to fit.
    bases.sort(key=lambda i: -specs[i].size[0] * specs[i].size[1])
    placed: dict[int, tuple[tuple[float, float, float], float]] = {}
    rects: list[np.ndarray] = []
    for i in bases:
        sx, sy, sz = specs[i].size
        margin = LAYOUT_MARGIN
        margin += extra * (GRASP_MARGIN - LAYOUT_MARGIN) if i in grasped_here else 0.0
        margin += extra * TALL_MARGIN if height[i] >= TALL_HEIGHT else 0.0
        k = 256
        yaw = rng.uniform(-np.pi, np.pi, size=k)
        cx, cy = rng.uniform(x0, x1, size=k), rng.uniform(y0, y1, size=k)
        cand = rect_corners(cx, cy, sx + 2 * margin, sy + 2 * margin, yaw)
        free = np.ones(k, dtype=bool)
        if rects:
            free = ~rects_overlap(cand, np.stack(rects)).any(axis=1)
        if not free.any():
            return None
        j = int(np.flatnonzero(free)[0])
        rects.append(cand[j])
        placed[i] = ((float(cx[j]), float(cy[j]), sz / 2.0), float(yaw[j]))
    return placed
