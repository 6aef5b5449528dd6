"""Reading a dataset that ``generate-data`` wrote (:mod:`.dataset`): scenes by index,
the training split's repeated indices, and whole splits as arrays in memory.

Apart from the writing side because training and evaluation only read: they need the
manifest, the shard layout and the label keys, not the env that renders scenes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import cv2
import h5py
import numpy as np

from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.learned.dataset import (
    FORMAT,
    LABEL_KEYS,
    MANIFEST,
    SPLITS,
    VERSION,
    GenerationConfig,
    shard_name,
)
from nesy_maniskill.symbolic.atoms import GroundAtom, Relation, SymbolicState


class DatasetError(ValueError):
    """A dataset directory that is missing, incomplete or of another format."""


class SceneDataset:
    """Read access to a generated dataset: splits, in-memory training arrays, frames."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        path = self.root / MANIFEST
        if not path.is_file():
            raise DatasetError(f"no {MANIFEST} in {self.root}; run `nesy-maniskill generate-data` first")
        try:
            manifest = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(f"{path} is not valid JSON: {e}") from None
        if manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
            raise DatasetError(
                f"{path} is not a {FORMAT} v{VERSION} manifest "
                f"(format={manifest.get('format')!r}, version={manifest.get('version')!r})"
            )
        if not manifest.get("complete"):
            raise DatasetError(f"{self.root} is incomplete; rerun generate-data to finish it")
        self.manifest = manifest
        self.config = GenerationConfig.from_dict(manifest["config"])
        self.splits: dict[str, list[int]] = {k: list(v) for k, v in manifest["splits"].items()}

    def __len__(self) -> int:
        return self.config.scenes

    def split(self, name: str) -> list[int]:
        if name not in SPLITS:
            raise ValueError(f"unknown split {name!r}; valid choices: {list(SPLITS)}")
        return self.splits[name]

    def _by_shard(self, indices: Sequence[int]) -> dict[int, list[tuple[int, int]]]:
        groups: dict[int, list[tuple[int, int]]] = {}
        for pos, i in enumerate(indices):
            if not 0 <= i < len(self):
                raise IndexError(f"scene {i} out of range 0..{len(self) - 1}")
            groups.setdefault(i // self.config.shard_size, []).append((pos, i % self.config.shard_size))
        return groups

    def read(self, indices: Sequence[int], keys: Sequence[str]) -> dict[str, np.ndarray]:
        """``keys`` of the scenes ``indices``, stacked in that order."""
        out: dict[str, np.ndarray] = {}
        for k, items in self._by_shard(list(indices)).items():
            with h5py.File(self.root / shard_name(k), "r") as f:
                uniq, inverse = np.unique([loc for _, loc in items], return_inverse=True)
                whole = len(uniq) > int(f.attrs["count"]) // 2  # one big read beats many small
                rows = [pos for pos, _ in items]
                for key in keys:
                    data = f[key][:][uniq] if whole else f[key][uniq]  # h5py wants increasing
                    if key not in out:
                        out[key] = np.empty((len(indices), *data.shape[1:]), dtype=data.dtype)
                    out[key][rows] = data[inverse]
        return out

    def scene(self, index: int) -> tuple[PerceptionFrame, SymbolicState]:
        """Scene ``index`` as a translator would see it, and its true state."""
        keys = ["rgb", "depth_mm", "instance", "intrinsics", "cam2world", "num_objects", "names",
                *LABEL_KEYS.values()]
        d = {k: v[0] for k, v in self.read([index], keys).items()}
        n = int(d["num_objects"])
        names = tuple(s.decode() for s in d["names"][:n])
        frame = PerceptionFrame(
            rgb=d["rgb"],
            depth=d["depth_mm"].astype(np.float32) / 1000.0,
            segmentation=d["instance"].astype(np.int32),
            intrinsics=d["intrinsics"],
            cam2world=d["cam2world"],
            object_names=names,
            seg_ids=tuple(range(1, n + 1)),
        )
        atoms = []
        for rel, key in LABEL_KEYS.items():
            lab = d[key][:n] if rel.arity == 1 else d[key][:n, :n]
            atoms += [GroundAtom(rel, tuple(names[i] for i in idx)) for idx in np.argwhere(lab)]
        return frame, SymbolicState.from_atoms(names, atoms)


def training_indices(dataset: SceneDataset, indices: Sequence[int]) -> list[int]:
    """``indices`` with On scenes repeated: all 3-4-object ones, every second larger one."""
    d = dataset.read(indices, ["num_objects", "on"])
    out, big_seen = list(indices), 0
    for i, n, on in zip(indices, d["num_objects"], d["on"], strict=True):
        if not on.any():
            continue
        if n <= 4:
            out.append(i)
        else:
            big_seen += 1
            if big_seen % 2 == 1:
                out.append(i)
    return out


@dataclass(frozen=True, eq=False)
class TrainArrays:
    """A split in memory, images resized to the network's input (M = ``MAX_OBJECTS``)."""

    indices: np.ndarray  # (K,) scene indices
    images: np.ndarray  # (K, 3, S, S) uint8
    boxes: np.ndarray  # (K, M, 4) float32
    valid: np.ndarray  # (K, M) bool: seen objects
    points: np.ndarray  # (K, M, 3) float32, 0 where unseen
    pairs: np.ndarray  # (K, M, M, 4) bool, PAIR_RELATIONS order
    clear: np.ndarray  # (K, M) bool
    num_objects: np.ndarray  # (K,) int64

    def __len__(self) -> int:
        return len(self.indices)

    def take(self, rows: np.ndarray) -> TrainArrays:
        return TrainArrays(**{f.name: getattr(self, f.name)[rows] for f in fields(self)})


def load_arrays(
    dataset: SceneDataset, indices: Sequence[int], image_size: int,
    pair_relations: Sequence[Relation],
) -> TrainArrays:
    """Load scenes into memory; images are area-resized to ``image_size`` squared."""
    keys = ["rgb", "boxes", "pixels", "points", "num_objects", *LABEL_KEYS.values()]
    images, rest = [], {k: [] for k in keys if k != "rgb"}
    step = 512  # bounded memory while reading full-size images
    for start in range(0, len(indices), step):
        d = dataset.read(indices[start:start + step], keys)
        for img in d["rgb"]:
            if img.shape[0] != image_size:
                img = cv2.resize(img, (image_size, image_size), interpolation=cv2.INTER_AREA)
            images.append(img.transpose(2, 0, 1))
        for k in rest:
            rest[k].append(d[k])
    cat = {k: np.concatenate(v) for k, v in rest.items()}
    points = np.nan_to_num(cat["points"], nan=0.0)
    return TrainArrays(
        indices=np.asarray(indices, dtype=np.int64),
        images=np.stack(images) if images else np.zeros((0, 3, image_size, image_size), np.uint8),
        boxes=cat["boxes"].astype(np.float32),
        valid=cat["pixels"] >= dataset.config.min_pixels,
        points=points.astype(np.float32),
        pairs=np.stack([cat[LABEL_KEYS[r]] for r in pair_relations], -1).astype(bool),
        clear=cat[LABEL_KEYS[Relation.CLEAR]].astype(bool),
        num_objects=cat["num_objects"].astype(np.int64),
    )
