"""The object catalogue made real: where ManiSkill's YCB models are installed, which
object set an env builds (``auto`` falls back to primitive stand-ins, warning once), and
one actor per :class:`~nesy_maniskill.tasks.objects.ObjectSpec`.

Kept apart from the catalogue (:mod:`nesy_maniskill.tasks.objects`) because this side
imports ManiSkill and SAPIEN: policies may read the catalogue, never the simulator.
"""

from __future__ import annotations

import json
import os
import warnings
from functools import cache
from pathlib import Path
from typing import Literal

from nesy_maniskill.tasks.objects import CATALOGUE, OBJECT_SETS, Y90, ObjectSpec


def ycb_dir() -> Path:
    """Where ManiSkill looks for its YCB asset (``$MS_ASSET_DIR/data/assets/mani_skill2_ycb``)."""
    from mani_skill import ASSET_DIR

    return Path(ASSET_DIR) / "assets" / "mani_skill2_ycb"


@cache
def ycb_available() -> bool:
    """True when every catalogue model is installed where ManiSkill's YCB builder reads it."""
    root = ycb_dir()
    info = root / "info_pick_v0.json"
    if not info.is_file():
        return False
    models = json.loads(info.read_text())
    return all(
        s.model_id in models and (root / "models" / s.model_id / "collision.ply").is_file()
        for s in CATALOGUE
    )


def resolve_object_set(object_set: str) -> Literal["ycb", "primitive"]:
    """Turn the user's choice into what will be built; ``auto`` warns once when it falls back."""
    if object_set not in OBJECT_SETS:
        raise ValueError(f"unknown object_set {object_set!r}; valid choices: {list(OBJECT_SETS)}")
    if object_set == "primitive":
        return "primitive"
    if ycb_available():
        return "ycb"
    if object_set == "ycb":
        raise FileNotFoundError(
            f"object_set='ycb' but the YCB models are not installed under {ycb_dir()}; run "
            "`python -m mani_skill.utils.download_asset ycb` or set MS_ASSET_DIR, "
            "or use object_set='primitive'"
        )
    _warn_fallback()
    return "primitive"


FALLBACK_WARNED = "NESY_MANISKILL_YCB_FALLBACK_WARNED"
"""Set in the environment once the fallback was reported, so that processes started from
this one (an evaluation's workers) do not report it again: once per run, not per worker."""


@cache
def _warn_fallback() -> None:
    if os.environ.get(FALLBACK_WARNED):
        return
    os.environ[FALLBACK_WARNED] = "1"
    warnings.warn(
        f"YCB models not found under {ycb_dir()}; using primitive stand-ins with YCB "
        "dimensions (object_set='auto'). Install them with "
        "`python -m mani_skill.utils.download_asset ycb` or set MS_ASSET_DIR.",
        stacklevel=3,
    )


def build_object(scene, spec: ObjectSpec, object_set: Literal["ycb", "primitive"], name: str, initial_pose):
    """Build one actor whose frame is the spec's rest frame (box centre, sides along x/y)."""
    import sapien

    builder = scene.create_actor_builder()
    material = sapien.pysapien.physx.PhysxMaterial(static_friction=1.0, dynamic_friction=0.8, restitution=0.0)
    half = spec.half_size
    if object_set == "ycb":
        local = sapien.Pose(q=list(spec.rest_quat))
        model = ycb_dir() / "models" / spec.model_id
        builder.add_multiple_convex_collisions_from_file(
            filename=str(model / "collision.ply"), pose=local, material=material, density=spec.density
        )
        builder.add_visual_from_file(filename=str(model / "textured.obj"), pose=local)
    else:
        render_mat = sapien.render.RenderMaterial(base_color=[*spec.color, 1.0], roughness=0.6)
        if spec.shape == "box":
            builder.add_box_collision(half_size=half, material=material, density=spec.density)
            builder.add_box_visual(half_size=half, material=render_mat)
        else:
            # SAPIEN cylinders run along x: turn them so the axis is z.
            up = sapien.Pose(q=list(Y90))
            radius = float(max(half[0], half[1]))
            builder.add_cylinder_collision(pose=up, radius=radius, half_length=float(half[2]), material=material, density=spec.density)
            builder.add_cylinder_visual(pose=up, radius=radius, half_length=float(half[2]), material=render_mat)
    builder.initial_pose = initial_pose
    return builder.build(name=name)
