"""Surface points of the catalogue models, for fitting them to depth (:mod:`.pose_fit`).

A model is its outer surface sampled about every ``spacing`` metres, with outward
normals, in the rest frame of :mod:`nesy_maniskill.tasks.objects` (centred on the
box centre, sides along x/y, upright). Two sources give the same frame:

* ``ycb``: the YCB mesh the env loads (``textured.obj`` under
  :func:`~nesy_maniskill.tasks.assets.ycb_dir`, turned by the spec's ``rest_quat``),
  so the rounded edges of a can or the bevel of a box are where the sensor sees them;
* ``primitive``: the box or cylinder of the spec's size, what the env builds when
  the models are not installed.

``auto`` takes the shape of what the catalogue entry says the object is (``spec.looks``: the
env built YCB models or stand-ins), the mesh only where the models are installed. Models are built once per
process (the largest mesh takes ~2 s to load).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Literal

import numpy as np

from nesy_maniskill.tasks.assets import ycb_available, ycb_dir
from nesy_maniskill.tasks.objects import ObjectSpec

ShapeSource = Literal["ycb", "primitive", "auto"]
SHAPE_SOURCES: tuple[str, ...] = ("ycb", "primitive", "auto")


@dataclass(frozen=True, eq=False)
class ModelShape:
    """One model's sampled surface: ``points`` and unit outward ``normals`` (M, 3) in
    its rest frame; ``size`` the catalogue's full extents."""

    model_id: str
    kind: Literal["box", "cylinder"]
    size: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    source: Literal["ycb", "primitive"]

    @property
    def yaw_period(self) -> float:
        """Yaw turns that leave the shape as it was: pi for a box, 0 for a cylinder
        (every yaw: it has none)."""
        return np.pi if self.kind == "box" else 0.0


def _grid(lo: float, hi: float, spacing: float) -> np.ndarray:
    n = max(2, int(np.ceil((hi - lo) / spacing)) + 1)
    return np.linspace(lo, hi, n)


def _box_surface(half: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    pts, nrm = [], []
    for axis in range(3):
        a, b = (k for k in range(3) if k != axis)
        u, v = np.meshgrid(_grid(-half[a], half[a], spacing), _grid(-half[b], half[b], spacing))
        for sign in (-1.0, 1.0):
            p = np.zeros((u.size, 3))
            p[:, a], p[:, b], p[:, axis] = u.ravel(), v.ravel(), sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    return np.concatenate(pts), np.concatenate(nrm)


def _cylinder_surface(radius: float, half_height: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    n_around = max(12, int(np.ceil(2 * np.pi * radius / spacing)))
    ang = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    a, z = np.meshgrid(ang, _grid(-half_height, half_height, spacing))
    side_n = np.column_stack([np.cos(a.ravel()), np.sin(a.ravel()), np.zeros(a.size)])
    side = side_n * radius + np.column_stack([np.zeros((a.size, 2)), z.ravel()])
    x, y = np.meshgrid(_grid(-radius, radius, spacing), _grid(-radius, radius, spacing))
    inside = x.ravel() ** 2 + y.ravel() ** 2 <= radius**2
    disc = np.column_stack([x.ravel()[inside], y.ravel()[inside]])
    pts, nrm = [side], [side_n]
    for sign in (-1.0, 1.0):
        pts.append(np.column_stack([disc, np.full(len(disc), sign * half_height)]))
        nrm.append(np.tile([0.0, 0.0, sign], (len(disc), 1)))
    return np.concatenate(pts), np.concatenate(nrm)


def _quat_matrix(wxyz: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _mesh_surface(spec: ObjectSpec, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    import trimesh  # comes with mani-skill; only needed where the YCB models are installed

    mesh = trimesh.load(ycb_dir() / "models" / spec.model_id / "textured.obj", force="mesh")
    count = max(500, int(np.ceil(mesh.area / spacing**2)))
    pts, faces = trimesh.sample.sample_surface(mesh, count, seed=0)
    rot = _quat_matrix(spec.rest_quat)
    return np.asarray(pts) @ rot.T, np.asarray(mesh.face_normals[faces]) @ rot.T


@cache
def model_shape(spec: ObjectSpec, source: ShapeSource = "auto", spacing: float = 0.004) -> ModelShape:
    """The sampled surface of ``spec`` from ``source`` (see the module doc)."""
    if source not in SHAPE_SOURCES:
        raise ValueError(f"unknown shape source {source!r}; valid choices: {list(SHAPE_SOURCES)}")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing!r}")
    use = "ycb" if source == "ycb" or (source == "auto" and spec.looks == "ycb" and ycb_available()) else "primitive"
    half = spec.half_size
    if use == "ycb":
        if not ycb_available():
            raise FileNotFoundError(f"shape source 'ycb' but the YCB models are not installed under {ycb_dir()}")
        pts, nrm = _mesh_surface(spec, spacing)
    elif spec.shape == "box":
        pts, nrm = _box_surface(half, spacing)
    else:
        pts, nrm = _cylinder_surface(float(max(half[0], half[1])), float(half[2]), spacing)
    for a in (pts, nrm):
        a.setflags(write=False)
    return ModelShape(spec.model_id, spec.shape, np.asarray(spec.size, dtype=float), pts, nrm, use)
