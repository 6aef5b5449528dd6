"""The ``end-to-end`` policy's demonstrations as data: what is stored, how it is coded.

The paper's neural end-to-end baseline ("ResNet + LSTM imitation") learns to map images
to skill calls by imitating an expert; the demonstrations are recorded by
``generate-data --demos`` (:mod:`nesy_maniskill.jobs.demos`, which runs the skills
benchmark's scripted oracle). This module is what the policy and its training share with
that recorder: the settings of a demo set (:class:`DemoConfig`, compared when resuming),
the network's view of an image (:func:`image_input`, the same at data time and at run
time), and the codes of goals, actions and outcomes as catalogue identities: kind (pick /
place / stop), object, target (an identity or the table). Data are HDF5 shards of
``shard_size`` episodes with a manifest (:func:`read_manifest`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from nesy_maniskill.registration import TASKS
from nesy_maniskill.seeding import derive_seed
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import GroundAtom, Relation
from nesy_maniskill.tasks.config import EnvConfig
from nesy_maniskill.tasks.objects import CATALOGUE

FORMAT = "nesy-maniskill-e2e-demos"
VERSION = 1
MANIFEST = "manifest.json"
MODEL_IDS: tuple[str, ...] = tuple(s.model_id for s in CATALOGUE)
TABLE_ID = len(MODEL_IDS)
"""The target index of the table (after the catalogue's identities)."""
NONE = -1
KINDS: tuple[str, ...] = ("pick", "place", "stop")
GOAL_RELATIONS: tuple[Relation, ...] = (Relation.ON, Relation.CLEAR)
MAX_GOAL_ATOMS = 4
TASK_NAMES: tuple[str, ...] = tuple(TASKS)


@dataclass(frozen=True)
class DemoConfig:
    """Everything that changes the demonstrations (compared when resuming)."""

    episodes: int = 150
    seed: int = 0
    shard_size: int = 10
    image_size: int = 128
    tasks: tuple[str, ...] = TASK_NAMES
    robot: str = "panda"
    max_decisions: int = 16
    max_failures: int = 3
    val_every: int = 7
    """Every ``val_every``-th episode is held out for validation."""
    sensor: str = "noisy"
    domain_randomization: bool = True
    object_set: str = "ycb"

    def __post_init__(self) -> None:
        for name in ("episodes", "shard_size", "image_size", "max_decisions", "max_failures", "val_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        bad = [t for t in self.tasks if t not in TASK_NAMES]
        if bad or not self.tasks:
            raise ValueError(f"unknown task(s) {bad or list(self.tasks)}; valid choices: {list(TASK_NAMES)}")

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "tasks": list(self.tasks)}

    def identity(self) -> dict[str, Any]:
        """What makes two demo sets the same, ``episodes`` aside: episode i depends on
        ``(seed, i)`` only, so a set grows (or is cut) by rerunning with another count."""
        return {k: v for k, v in self.to_dict().items() if k != "episodes"}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DemoConfig:
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown demo settings {unknown}; valid: {sorted(valid)}")
        return cls(**{**data, "tasks": tuple(data.get("tasks", TASK_NAMES))})

    @property
    def num_shards(self) -> int:
        return -(-self.episodes // self.shard_size)

    def world(self, task: str) -> EnvConfig:
        """The world the demonstrations of ``task`` run in."""
        return EnvConfig(task=task, robot=self.robot, object_set=self.object_set, sensor=self.sensor,
                         domain_randomization=self.domain_randomization)

    def task_of(self, index: int) -> str:
        return self.tasks[index % len(self.tasks)]

    def reset_seed(self, index: int) -> int:
        """Episode ``index``'s reset seed, derived (far from the evaluation's seeds 0, 1, ...)."""
        return derive_seed(self.seed, "e2e-demo", index)

    def is_val(self, index: int) -> bool:
        return index % self.val_every == self.val_every - 1


def image_input(rgb: np.ndarray, size: int) -> np.ndarray:
    """The network's view of a sensor RGB image: (size, size, 3) uint8, area-resampled
    (the same function at data time and at run time, so both see the same pixels)."""
    rgb = np.asarray(rgb, dtype=np.uint8)
    if rgb.shape[:2] == (size, size):
        return rgb
    return cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)


def goal_codes(goal: Sequence[GroundAtom], identities: dict[str, int]) -> np.ndarray:
    """(MAX_GOAL_ATOMS, 3) int: (relation index, first identity, second identity or -1) per atom."""
    out = np.full((MAX_GOAL_ATOMS, 3), NONE, dtype=np.int16)
    if len(goal) > MAX_GOAL_ATOMS:
        raise ValueError(f"goals of at most {MAX_GOAL_ATOMS} atoms are encoded, got {len(goal)}")
    for i, atom in enumerate(goal):
        if atom.relation not in GOAL_RELATIONS:
            raise ValueError(f"goal relation {atom.relation} is not one of {GOAL_RELATIONS}")
        args = [identities[a] for a in atom.args]
        out[i] = (GOAL_RELATIONS.index(atom.relation), args[0], args[1] if len(args) > 1 else NONE)
    return out


def action_codes(action: SymbolicAction | None, identities: dict[str, int]) -> tuple[int, int, int]:
    """(kind, object, target) of an action: stop is (2, -1, -1), pick (0, x, -1)."""
    if action is None:
        return KINDS.index("stop"), NONE, NONE
    obj = identities[action.args[0]]
    if action.kind is ActionKind.PICK:
        return KINDS.index("pick"), obj, NONE
    if action.kind is ActionKind.PLACE:
        dest = action.args[1]
        return KINDS.index("place"), obj, TABLE_ID if dest == TABLE else identities[dest]
    raise ValueError(f"demonstrations hold pick, place and stop only, got {action.kind}")


def outcome_codes(last: ActionOutcome | None, identities: dict[str, int]) -> tuple[int, int, int, int]:
    """The previous call as the network's history input: its codes and success (-1: none yet)."""
    if last is None:
        return NONE, NONE, NONE, NONE
    return (*action_codes(last.action, identities), int(bool(last.success)))


def action_of(codes: Sequence[int], names: Sequence[str], models: Sequence[int]) -> SymbolicAction | None:
    """The symbolic action of (kind, object, target) codes in an episode whose objects
    ``names`` have catalogue indices ``models``: identities are mapped back to names."""
    kind, obj, target = (int(c) for c in codes)
    if KINDS[kind] == "stop":
        return None
    name = {int(m): n for n, m in zip(names, models, strict=True)}
    if KINDS[kind] == "pick":
        return SymbolicAction(ActionKind.PICK, (name[obj],))
    return SymbolicAction(ActionKind.PLACE, (name[obj], TABLE if target == TABLE_ID else name[target]))


# ---------------------------------------------------------------------- shards
def shard_name(k: int) -> str:
    return f"demos_{k:05d}.h5"


def shard_range(config: DemoConfig, k: int) -> range:
    return range(k * config.shard_size, min((k + 1) * config.shard_size, config.episodes))


def read_manifest(out: Path) -> dict:
    """The manifest of a demo set, or a one-line error saying what is wrong with it."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ValueError(f"{out} holds no demo set (no {MANIFEST}); make one with generate-data --demos")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e})") from None
    if data.get("format") != FORMAT:
        raise ValueError(f"{out} is not a demo set (format {data.get('format')!r}, expected {FORMAT!r})")
    return data
