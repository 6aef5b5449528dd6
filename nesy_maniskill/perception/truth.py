"""Object estimates from the simulator's truth, for the ``oracle`` and ``noisy`` translators.

Visibility is measured the way a renderer would define it: the object's segmentation
pixels in the frame over the pixels of its unoccluded silhouette, which for these
convex objects is the convex hull of the projected shape (box corners or cylinder
rims; the part outside the image counts as hidden).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.geometry import convex_silhouette, project
from nesy_maniskill.symbolic.atoms import ObjectEstimate, diagonal_covariance

_EXACT = diagonal_covariance(0.0, 0.0, 0.0, 0.0)
_RIM = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)


def _local_outline(shape: str, half: np.ndarray) -> np.ndarray:
    """Points whose convex hull is the object (in its own frame)."""
    if shape == "cylinder":
        r = float(max(half[0], half[1]))
        ring = np.stack([r * np.cos(_RIM), r * np.sin(_RIM)], axis=-1)
        return np.concatenate(
            [np.column_stack([ring, np.full(len(ring), z)]) for z in (-half[2], half[2])]
        )
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return signs * half


def true_visibility(env: Any, frame: PerceptionFrame) -> dict[str, float]:
    """Visible share of each object's silhouette in ``frame`` (0 when not in view)."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    poses = base.object_poses()
    out: dict[str, float] = {}
    for name, sid in zip(frame.object_names, frame.seg_ids, strict=True):
        pose = poses[name]
        spec = base.object_specs[name]
        local = _local_outline(spec.shape, spec.half_size)
        world = local @ pose[:3, :3].T + pose[:3, 3]
        uv, z = project(world, frame.intrinsics, frame.world2cam)
        n_seen = int(np.sum(frame.segmentation == sid))
        if np.any(z <= 0):  # partly behind the camera: only what is seen can be counted
            out[name] = 1.0 if n_seen else 0.0
            continue
        _, area = convex_silhouette(uv, frame.shape)
        out[name] = float(min(1.0, n_seen / area)) if area > 0 else 0.0
    return out


def true_estimates(env: Any, frame: PerceptionFrame) -> dict[str, ObjectEstimate]:
    """True centre, size and yaw of every frame object, with measured visibility and a
    zero covariance (the truth is exact)."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    vis = true_visibility(base, frame)
    poses = base.object_poses()
    out: dict[str, ObjectEstimate] = {}
    for name in frame.object_names:
        pose = poses[name]
        size = tuple(float(s) for s in base.object_specs[name].size)
        yaw = float(np.arctan2(pose[1, 0], pose[0, 0]))
        out[name] = ObjectEstimate(
            name, tuple(float(v) for v in pose[:3, 3]), size, yaw, vis[name], _EXACT
        )
    return out
