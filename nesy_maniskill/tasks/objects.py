"""The stackable object catalogue, in YCB models or primitive stand-ins.

Each :class:`ObjectSpec` describes one YCB model in the *rest frame* the tasks use: the
model is turned so that it lies in its most stable pose (boxes flat on their largest
face, cans upright) with its sides along x/y, and ``size`` is the full extent along
x, y, z in that frame. Actors are built with that frame as their own, so an actor's
pose is "where the box centre is and how it is yawed", for YCB models and primitives
alike, and ground truth needs nothing but pose and size.

Only objects that rest stably and have flat tops are in the catalogue (the mug and
cups are left out). Whether an object can be picked is decided by its smallest
horizontal side against :data:`MAX_GRASP_WIDTH`, so scenes do not depend on the robot.

This module is the catalogue alone (plain data, no simulator): policies and perception
read it like a robot's object database. Where the YCB models are installed and how an
actor is built from a spec is :mod:`nesy_maniskill.tasks.assets`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

ObjectSet = Literal["ycb", "primitive", "auto"]
OBJECT_SETS: tuple[str, ...] = ("ycb", "primitive", "auto")
Looks = Literal["ycb", "primitive"]
"""How an object appears: the YCB model's mesh and texture, or its stand-in's flat ``color``."""

MAX_GRASP_WIDTH = 0.07
"""Widest side a gripper can close on, with margin: Panda opens 8 cm (the UR5 uses the same hand)."""

Y90 = (float(np.cos(np.pi / 4)), 0.0, float(np.sin(np.pi / 4)), 0.0)  # wxyz, +90 deg about y
"""A quarter turn about y (wxyz): the rest frame of the boxes that lie on a long side, and
how SAPIEN's x-axis cylinders are stood upright."""
_ID = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObjectSpec:
    """One stackable object: YCB id, shape of its primitive stand-in, rest-frame size.

    ``looks`` says which of the two the entry describes, as a robot's object database
    knows what its objects look like: :data:`CATALOGUE` lists the YCB models, and an env
    built with the stand-ins hands out its entries with ``looks="primitive"``
    (``NeSyStackEnv.catalogue``), so an appearance model can be chosen for them."""

    model_id: str
    shape: Literal["box", "cylinder"]
    size: tuple[float, float, float]  # full extents in the rest frame (m)
    rest_quat: tuple[float, float, float, float]  # wxyz: YCB model frame -> rest frame
    color: tuple[float, float, float]
    density: float  # kg / m^3, as in ManiSkill's YCB metadata
    looks: Looks = "ycb"

    def __post_init__(self) -> None:
        if self.looks not in ("ycb", "primitive"):
            raise ValueError(f"looks must be 'ycb' or 'primitive', got {self.looks!r}")

    @property
    def half_size(self) -> np.ndarray:
        return np.asarray(self.size) / 2.0

    @property
    def graspable(self) -> bool:
        return min(self.size[0], self.size[1]) <= MAX_GRASP_WIDTH

    @property
    def footprint(self) -> tuple[float, float]:
        """(short, long) horizontal sides."""
        a, b = sorted(self.size[:2])
        return a, b

    def fits_on(self, support: ObjectSpec, margin: float = 0.01) -> bool:
        """Larger below smaller: both horizontal sides no bigger than the support's (+ margin)."""
        s_short, s_long = self.footprint
        b_short, b_long = support.footprint
        return s_short <= b_short + margin and s_long <= b_long + margin

    @property
    def mass(self) -> float:
        vol = float(np.prod(self.size))
        if self.shape == "cylinder":
            vol *= np.pi / 4
        return self.density * vol


CATALOGUE: tuple[ObjectSpec, ...] = (
    ObjectSpec("002_master_chef_can", "cylinder", (0.1025, 0.1024, 0.1402), _ID, (0.20, 0.35, 0.70), 367.9),
    ObjectSpec("003_cracker_box", "box", (0.2134, 0.1639, 0.0718), Y90, (0.80, 0.15, 0.10), 179.8),
    ObjectSpec("004_sugar_box", "box", (0.1760, 0.0933, 0.0479), Y90, (0.95, 0.85, 0.30), 787.1),
    ObjectSpec("005_tomato_soup_can", "cylinder", (0.0679, 0.0677, 0.1019), _ID, (0.70, 0.20, 0.15), 1000.8),
    ObjectSpec("007_tuna_fish_can", "cylinder", (0.0856, 0.0855, 0.0335), _ID, (0.35, 0.45, 0.65), 937.4),
    ObjectSpec("008_pudding_box", "box", (0.1127, 0.0897, 0.0389), _ID, (0.55, 0.35, 0.20), 539.2),
    ObjectSpec("009_gelatin_box", "box", (0.0729, 0.0891, 0.0301), _ID, (0.85, 0.25, 0.30), 550.4),
    ObjectSpec("010_potted_meat_can", "box", (0.1015, 0.0573, 0.0835), _ID, (0.25, 0.35, 0.75), 890.9),
    ObjectSpec("036_wood_block", "box", (0.2060, 0.0899, 0.0905), Y90, (0.80, 0.65, 0.45), 456.8),
    ObjectSpec("061_foam_brick", "box", (0.0520, 0.0776, 0.0512), _ID, (0.85, 0.10, 0.10), 143.7),
    ObjectSpec("077_rubiks_cube", "box", (0.0581, 0.0590, 0.0579), _ID, (0.20, 0.60, 0.30), 500.3),
)
SPECS: dict[str, ObjectSpec] = {s.model_id: s for s in CATALOGUE}
