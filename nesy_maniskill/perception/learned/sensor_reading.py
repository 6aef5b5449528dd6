"""Reading a ``generate-data`` set for ``learned-rgbd``: frames as the robot gets them, and
training arrays with identity targets and the foreground point grids.

Each scene's :class:`~nesy_maniskill.perception.sensing.SensorFrame` is rebuilt from what
was stored (images, calibration, the arm's posed surface, the episode's catalogue), and its
foreground grid is computed from it by the very function inference uses
(:func:`.sensor_features.foreground_grid`). The ground truth (segment boxes, model ids,
labels, true AABBs) only makes targets and scores.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import cv2
import numpy as np

from nesy_maniskill.perception.learned.dataset import LABEL_KEYS
from nesy_maniskill.perception.learned.reading import SceneDataset
from nesy_maniskill.perception.learned.sensor_features import foreground_grid
from nesy_maniskill.perception.learned.sensor_model import catalogue_indices
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import GroundAtom, Relation, SymbolicState
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.objects import SPECS

_FRAME_KEYS = ("rgb", "depth_mm", "intrinsics", "cam2world", "num_objects", "names", "model_ids",
               "robot_points", "robot_qpos", "robot_spacing")


def _frame(d: dict[str, np.ndarray]) -> SensorFrame:
    n = int(d["num_objects"])
    names = tuple(s.decode() for s in d["names"][:n])
    return SensorFrame(
        rgb=d["rgb"],
        depth=d["depth_mm"].astype(np.float32) / 1000.0,
        intrinsics=d["intrinsics"],
        cam2world=d["cam2world"],
        object_names=names,
        catalogue=tuple(SPECS[m.decode()] for m in d["model_ids"][:n]),
        robot=RobotBody(qpos=d["robot_qpos"], points=np.asarray(d["robot_points"]).reshape(-1, 3),
                        spacing=float(d["robot_spacing"])),
    )


@dataclass(frozen=True, eq=False)
class SceneTruth:
    """What scores a frame: the true state, segment boxes (n, 4), pixels (n,), AABBs (n, 3)."""

    state: SymbolicState
    boxes: np.ndarray
    pixels: np.ndarray
    aabb_lo: np.ndarray
    aabb_hi: np.ndarray


def sensor_scene(dataset: SceneDataset, index: int) -> tuple[SensorFrame, SceneTruth]:
    """Scene ``index`` as ``learned-rgbd`` sees it, and its ground truth."""
    keys = [*_FRAME_KEYS, "boxes", "pixels", "aabb_lo", "aabb_hi", *LABEL_KEYS.values()]
    d = {k: v[0] for k, v in dataset.read([index], keys).items()}
    frame = _frame(d)
    n = len(frame.object_names)
    atoms = []
    for rel, key in LABEL_KEYS.items():
        lab = d[key][:n] if rel.arity == 1 else d[key][:n, :n]
        atoms += [GroundAtom(rel, tuple(frame.object_names[i] for i in idx)) for idx in np.argwhere(lab)]
    truth = SceneTruth(SymbolicState.from_atoms(frame.object_names, atoms), d["boxes"][:n],
                       d["pixels"][:n], d["aabb_lo"][:n], d["aabb_hi"][:n])
    return frame, truth


@dataclass(frozen=True, eq=False)
class SensorArrays:
    """A split in memory (K scenes, M = MAX_OBJECTS, G = GRID)."""

    indices: np.ndarray  # (K,)
    images: np.ndarray  # (K, 3, S, S) uint8
    boxes: np.ndarray  # (K, M, 4) segment boxes
    valid: np.ndarray  # (K, M) seen objects
    model_index: np.ndarray  # (K, M) catalogue index (0 for padding)
    pairs: np.ndarray  # (K, M, M, 4) PAIR_RELATIONS order
    clear: np.ndarray  # (K, M)
    num_objects: np.ndarray  # (K,)
    grids: np.ndarray  # (K,) ForegroundGrid objects

    def __len__(self) -> int:
        return len(self.indices)

    def take(self, rows: np.ndarray) -> SensorArrays:
        return SensorArrays(**{f.name: getattr(self, f.name)[rows] for f in fields(self)})


def load_sensor_arrays(dataset: SceneDataset, indices: Sequence[int], image_size: int,
                       pair_relations: Sequence[Relation]) -> SensorArrays:
    """Load scenes (repeats allowed, computed once) with their foreground grids."""
    uniq, inverse = np.unique(np.asarray(indices, dtype=np.int64), return_inverse=True)
    keys = [*_FRAME_KEYS, "boxes", "pixels", *LABEL_KEYS.values()]
    if not len(uniq):
        raise ValueError("no scenes to load")
    out: dict[str, list] = {name: [] for name in ("images", "boxes", "valid", "model_index", "pairs",
                                                   "clear", "num_objects", "grids")}
    for start in range(0, len(uniq), 256):
        d = dataset.read(uniq[start:start + 256].tolist(), keys)
        for r in range(len(d["rgb"])):
            row = {key: v[r] for key, v in d.items()}
            frame = _frame(row)
            grid = foreground_grid(frame.rgb, frame.depth, frame.intrinsics, frame.cam2world, frame.robot)
            img = frame.rgb
            if img.shape[0] != image_size:
                img = cv2.resize(img, (image_size, image_size), interpolation=cv2.INTER_AREA)
            n = int(row["num_objects"])
            ids = np.zeros(row["boxes"].shape[0], dtype=np.int64)
            ids[:n] = catalogue_indices([s.model_id for s in frame.catalogue])
            out["images"].append(img.transpose(2, 0, 1))
            out["boxes"].append(row["boxes"].astype(np.float32))
            out["valid"].append(row["pixels"] >= dataset.config.min_pixels)
            out["model_index"].append(ids)
            out["pairs"].append(np.stack([row[LABEL_KEYS[rel]] for rel in pair_relations], -1).astype(bool))
            out["clear"].append(row[LABEL_KEYS[Relation.CLEAR]].astype(bool))
            out["num_objects"].append(n)
            out["grids"].append(grid)
    arrays = {name: np.stack(v) for name, v in out.items() if name != "grids"}
    arrays["grids"] = np.empty(len(out["grids"]), dtype=object)
    arrays["grids"][:] = out["grids"]
    return SensorArrays(indices=uniq[inverse], **{name: v[inverse] for name, v in arrays.items()})
