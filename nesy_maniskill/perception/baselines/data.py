"""Training arrays of the learned baselines from a ``generate-data`` set.

Each stored scene is rebuilt as the robot's :class:`SensorFrame`
(:func:`~nesy_maniskill.perception.learned.sensor_reading.sensor_scene`) and run through
the ``rgbd`` detector by :func:`.features.object_features`, the function the translators
run; the stored ground truth only gives the labels. Objects are padded to
``MAX_OBJECTS``; unseen objects are in the arrays (``seen`` False) but no loss or axiom
is about them, since at run time their atoms are 0.5 whatever the model says.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from nesy_maniskill.perception.baselines.features import N_OBJECT, object_features
from nesy_maniskill.perception.learned.dataset import MANIFEST
from nesy_maniskill.perception.learned.reading import SceneDataset
from nesy_maniskill.perception.learned.sensor_reading import sensor_scene
from nesy_maniskill.perception.rgbd.translator import RGBDTranslator
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.labels import truth_arrays
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

PAIR_RELATIONS: tuple[Relation, ...] = (Relation.ON, Relation.LEFT_OF, Relation.CLOSE_TO, Relation.TOUCHING)
"""The binary relations, in the order of the models' pair outputs."""


@dataclass(frozen=True, eq=False)
class DetectorArrays:
    """K scenes (M = MAX_OBJECTS objects, padded)."""

    indices: np.ndarray  # (K,) scene indices
    features: np.ndarray  # (K, M, N_OBJECT) float32
    seen: np.ndarray  # (K, M) bool
    pairs: np.ndarray  # (K, M, M, 4) bool, PAIR_RELATIONS order
    clear: np.ndarray  # (K, M) bool
    num_objects: np.ndarray  # (K,)

    def __len__(self) -> int:
        return len(self.indices)

    def take(self, rows: np.ndarray) -> DetectorArrays:
        return DetectorArrays(**{f.name: getattr(self, f.name)[rows] for f in fields(self)})


def detector_arrays(dataset: SceneDataset, indices: Sequence[int], detector: RGBDTranslator,
                    progress: bool = False) -> DetectorArrays:
    """The scenes ``indices`` through the detector, with their labels."""
    from tqdm import tqdm

    idx = [int(i) for i in indices]
    if not idx:
        raise ValueError("no scenes to read")
    k, m = len(idx), MAX_OBJECTS
    feats = np.zeros((k, m, N_OBJECT), dtype=np.float32)
    seen = np.zeros((k, m), dtype=bool)
    pairs = np.zeros((k, m, m, len(PAIR_RELATIONS)), dtype=bool)
    clear = np.zeros((k, m), dtype=bool)
    counts = np.zeros(k, dtype=np.int64)
    t0 = time.perf_counter()
    for r, i in enumerate(tqdm(idx, disable=not progress, unit="scene", desc="rgbd features")):
        frame, truth = sensor_scene(dataset, i)
        n = counts[r] = len(frame.object_names)
        obj = object_features(frame, detector)
        feats[r, :n], seen[r, :n] = obj.features, obj.seen
        labels = truth_arrays(truth.state)
        for c, rel in enumerate(PAIR_RELATIONS):
            pairs[r, :n, :n, c] = labels[rel]
        clear[r, :n] = labels[Relation.CLEAR]
    if progress:
        print(f"rgbd features of {k} scenes in {time.perf_counter() - t0:.0f} s")
    return DetectorArrays(np.array(idx), feats, seen, pairs, clear, counts)


def cache_key(dataset: SceneDataset, detector: RGBDTranslator) -> str:
    """What the arrays of a data set depend on: its manifest, the detector's settings and
    its identity models' bytes (a digest)."""
    h = hashlib.sha256((dataset.root / MANIFEST).read_bytes())
    h.update(repr(detector.config).encode())
    for path in (detector.config.identity_path, detector.config.primitive_identity_path):
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def split_arrays(dataset: SceneDataset, splits: dict[str, Sequence[int]], detector: RGBDTranslator,
                 cache: str | Path | None = None, progress: bool = False) -> dict[str, DetectorArrays | None]:
    """``detector_arrays`` of each named split (None for an empty one), read from the
    ``.npz`` ``cache`` when it holds the same scenes of the same data set through the same
    detector, else computed (and written there): the LTN and PrediNet runs on one data set
    share the detector's pass."""
    key = cache_key(dataset, detector)
    names = [f.name for f in fields(DetectorArrays)]
    path = None if cache is None else Path(cache)
    if path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as data:
            same = str(data["key"]) == key and all(
                np.array_equal(data[f"{split}.indices"], np.asarray(idx)) if idx else f"{split}.indices" not in data
                for split, idx in splits.items())
            if same:
                return {split: DetectorArrays(**{n: data[f"{split}.{n}"] for n in names}) if idx else None
                        for split, idx in splits.items()}
    out = {split: detector_arrays(dataset, idx, detector, progress) if idx else None for split, idx in splits.items()}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        flat = {f"{split}.{n}": getattr(a, n) for split, a in out.items() if a is not None for n in names}
        tmp = path.with_name(path.name + ".partial.npz")
        np.savez_compressed(tmp, key=np.array(key), **flat)
        tmp.replace(path)
    return out


@dataclass(frozen=True, eq=False)
class Batch:
    """Training scenes as tensors (B scenes, M objects): raw features, seen mask, labels."""

    features: torch.Tensor  # (B, M, N_OBJECT)
    seen: torch.Tensor  # (B, M) bool
    pairs: torch.Tensor  # (B, M, M, 4) bool
    clear: torch.Tensor  # (B, M) bool

    def permuted(self, generator: torch.Generator) -> Batch:
        """The same scenes with each scene's object slots in a random order (labels moved
        with them): an augmentation for models that read the slots in order, as PrediNet's
        flattened queries do; the atoms are the same."""
        b, m = self.seen.shape
        perm = torch.argsort(torch.rand(b, m, generator=generator), dim=1)
        rows = torch.arange(b)[:, None]
        pairs = self.pairs[rows[:, :, None], perm[:, :, None], perm[:, None, :]]
        return Batch(self.features[rows, perm], self.seen[rows, perm], pairs, self.clear[rows, perm])

    @classmethod
    def of(cls, arrays: DetectorArrays, rows: np.ndarray | None = None, device: str | torch.device = "cpu") -> Batch:
        a = arrays if rows is None else arrays.take(rows)
        return cls(*(torch.as_tensor(v, device=device) for v in (a.features, a.seen, a.pairs, a.clear)))
