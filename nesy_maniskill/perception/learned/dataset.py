"""The learned translator's dataset: scenes of our own stacking env, in HDF5 shards.

Each scene is one reset of ``NeSySimpleStack-v1`` (YCB objects, goal template
``On(A,B)``, the least constraining one: the goal plays no part in perception) seen by
the scene camera: RGB, depth and instance segmentation, plus its ground truth: dense
label arrays of all five relations from ``env.symbolic_state()``, 2D boxes of every
object's segment, the median back-projected point of each segment (the 3D input of
the edge features) and the objects' true AABBs (for evaluation only; no model input
comes from them), and the arm's posed surface points, joint positions and point spacing
(``robot_points``, ``robot_qpos`` as variable-length rows, ``robot_spacing``), from which
``learned-rgbd`` masks the arm out as on the robot. ``sensor`` and
``domain_randomization`` are the env's options the scenes are rendered through
(``learned-rgbd`` is trained on ``noisy`` with randomization).

Balancing, as we read the paper:

* object counts: 3-10, with 3- and 4-object scenes drawn ``small_scene_ratio`` (3) times
  as often as each larger count, i.e. P(3) = P(4) = 1/4 and P(5..10) = 1/12 each;
* stacking: a 3-4-object scene is a stacking configuration with probability
  ``small_stack_prob`` (0.4): the env then tries to start two objects stacked
  (``prestack_prob = 1``; fewer when the drawn objects do not fit on each other),
  otherwise none (``prestack_prob = 0``); larger scenes use ``large_prestack_prob``;
* "scenes with On duplicated 100 % / 50 %": in the *training* split, a scene whose true
  state has an On atom is seen twice per epoch if it has 3-4 objects (100 %
  duplicated) and, for every second such scene with more objects, twice as well (50 %
  duplicated). This is done by repeating indices (:func:`.reading.training_indices`), not by
  storing copies.

The per-scene object count and stacking choice are set on the env before each reset
(``num_objects_range`` and ``prestack_prob``, the attributes its constructor fills), so
one env serves all scenes. Generation is resumable (finished shards are skipped) and
deterministic per seed: scene ``i`` depends only on ``(seed, i)``, up to PhysX's
contact caches, which depend on what the process simulated before (settled poses may
differ in the last digits between a fresh and a resumed run).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from nesy_maniskill.perception.base import SCENE_CAMERA, PerceptionFrame
from nesy_maniskill.registration import TASKS
from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.symbolic.atoms import RELATIONS, Relation
from nesy_maniskill.symbolic.labels import truth_arrays
from nesy_maniskill.tasks import config as tasks_config
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.config import EnvConfig
from nesy_maniskill.tasks.scenes import MAX_OBJECTS, MIN_OBJECTS
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR

FORMAT = "nesy-maniskill-learned-dataset"
VERSION = 1
TASK = "simple_stack"
ENV_ID = TASKS[TASK]
GOAL_TEMPLATE = "On(A,B)"
MANIFEST = "manifest.json"
SPLITS = ("train", "val", "test")
LABEL_KEYS: dict[Relation, str] = {rel: rel.name.lower() for rel in RELATIONS}
"""HDF5 dataset name of each relation's labels (``on``, ``left_of``, ...)."""


@dataclass(frozen=True)
class GenerationConfig:
    """What ``generate`` renders; everything that changes the data is in here."""

    scenes: int = 10047
    seed: int = 0
    shard_size: int = 256
    image_size: int = 224
    object_set: str = "ycb"
    small_scene_ratio: float = 3.0
    small_stack_prob: float = 0.4
    large_prestack_prob: float = 0.5
    val_fraction: float = 0.1
    test_fraction: float = 0.1
    min_pixels: int = 10
    sensor: str = DEFAULT_SENSOR
    domain_randomization: bool = False

    def __post_init__(self) -> None:
        for name in ("scenes", "shard_size", "image_size", "min_pixels"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.object_set not in ("ycb", "primitive"):
            raise ValueError(f"object_set must be 'ycb' or 'primitive', got {self.object_set!r}")
        if not self.small_scene_ratio > 0:
            raise ValueError(f"small_scene_ratio must be > 0, got {self.small_scene_ratio}")
        for name in ("small_stack_prob", "large_prestack_prob", "val_fraction", "test_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)}")
        if self.val_fraction + self.test_fraction >= 1.0:
            raise ValueError("val_fraction + test_fraction must be < 1 (some scenes must train)")
        self.world().check()  # the sensor model and domain randomization, as the env takes them

    def to_dict(self) -> dict[str, Any]:
        """The settings; the sensor ones only when not the defaults, so data sets made
        before they existed (the shipped checkpoint's) keep resuming and comparing equal."""
        d = dataclasses.asdict(self)
        for name in ("sensor", "domain_randomization"):
            if d[name] == getattr(GenerationConfig, name):
                del d[name]
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GenerationConfig:
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown generation setting(s) {unknown}; valid: {sorted(valid)}")
        return cls(**data)

    def world(self) -> EnvConfig:
        """The one world all scenes are rendered in."""
        return EnvConfig(
            task=TASK, object_set=self.object_set, num_objects=(MIN_OBJECTS, MAX_OBJECTS),
            goal_template=GOAL_TEMPLATE, sensor=self.sensor, domain_randomization=self.domain_randomization,
            camera_size=self.image_size,
        )

    @property
    def num_shards(self) -> int:
        return -(-self.scenes // self.shard_size)


@dataclass(frozen=True)
class ScenePlan:
    """How scene ``index`` is drawn: object count, stacking probability, reset seed."""

    index: int
    num_objects: int
    prestack_prob: float
    reset_seed: int


def object_count_probs(config: GenerationConfig) -> np.ndarray:
    """P(n objects) for n = 3..10 (see the module docstring)."""
    counts = np.arange(MIN_OBJECTS, MAX_OBJECTS + 1)
    w = np.where(counts <= 4, config.small_scene_ratio, 1.0)
    return w / w.sum()


def plan_scene(config: GenerationConfig, index: int) -> ScenePlan:
    """The plan of scene ``index``, a pure function of ``(config.seed, index)``."""
    rng = derive_rng(config.seed, index)
    n = int(rng.choice(np.arange(MIN_OBJECTS, MAX_OBJECTS + 1), p=object_count_probs(config)))
    if n <= 4:
        prestack = 1.0 if rng.random() < config.small_stack_prob else 0.0
    else:
        prestack = config.large_prestack_prob
    return ScenePlan(index, n, prestack, int(rng.integers(0, 2**31 - 1)))


def split_indices(config: GenerationConfig) -> dict[str, list[int]]:
    """Scene indices of each split: a seeded permutation cut into test, val and train."""
    # key 2**31 lies beyond every scene index; kept so the committed checkpoint's split holds
    perm = derive_rng(config.seed, 2**31).permutation(config.scenes)
    n_test = int(round(config.test_fraction * config.scenes))
    n_val = int(round(config.val_fraction * config.scenes))
    return {
        "test": sorted(int(i) for i in perm[:n_test]),
        "val": sorted(int(i) for i in perm[n_test:n_test + n_val]),
        "train": sorted(int(i) for i in perm[n_test + n_val:]),
    }


# ---------------------------------------------------------------------- one scene
@dataclass(frozen=True, eq=False)
class SceneRecord:
    """One rendered scene, as stored (objects padded to ``MAX_OBJECTS`` where arrays are)."""

    plan: ScenePlan
    names: tuple[str, ...]
    model_ids: tuple[str, ...]
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_mm: np.ndarray  # (H, W) uint16, 0 = no return
    instance: np.ndarray  # (H, W) uint8: 0 = no object, k + 1 = object k
    intrinsics: np.ndarray
    cam2world: np.ndarray
    boxes: np.ndarray  # (n, 4) normalised segmentation boxes
    pixels: np.ndarray  # (n,) segment sizes
    points: np.ndarray  # (n, 3) median back-projected points, NaN when unseen
    aabb_lo: np.ndarray  # (n, 3) true
    aabb_hi: np.ndarray
    labels: dict[Relation, np.ndarray]
    robot: RobotBody  # the arm's joint state and posed surface at the capture

    @property
    def num_objects(self) -> int:
        return len(self.names)


def render_scene(env: Any, plan: ScenePlan, min_pixels: int) -> SceneRecord:
    """Reset ``env`` as ``plan`` says and record what the scene camera and the truth say."""
    from nesy_maniskill.perception.learned.features import mask_points, segmentation_boxes  # torch

    base = env.unwrapped
    base.num_objects_range = (plan.num_objects, plan.num_objects)
    base.prestack_prob = plan.prestack_prob
    env.reset(seed=plan.reset_seed)
    names = base.object_names
    seg_ids = base.object_segmentation_ids()
    capture = base.capture((SCENE_CAMERA,))[SCENE_CAMERA]
    frame = PerceptionFrame.from_capture(capture, names, seg_ids)
    instance = np.zeros(frame.shape, dtype=np.uint8)
    for k, sid in enumerate(frame.seg_ids):
        instance[frame.segmentation == sid] = k + 1
    ids = np.arange(1, len(names) + 1)
    boxes, pixels = segmentation_boxes(instance, ids, min_pixels)
    points = mask_points(frame.depth, instance, ids, frame.intrinsics, frame.cam2world, min_pixels)
    lo, hi = base.object_boxes()
    return SceneRecord(
        plan=plan,
        names=tuple(names),
        model_ids=tuple(base.object_specs[n].model_id for n in names),
        rgb=frame.rgb,
        depth_mm=np.rint(frame.depth * 1000.0).astype(np.uint16),
        instance=instance,
        intrinsics=frame.intrinsics,
        cam2world=frame.cam2world,
        boxes=boxes,
        pixels=pixels,
        points=points,
        aabb_lo=lo,
        aabb_hi=hi,
        labels=truth_arrays(base.symbolic_state()),
        robot=capture.robot,
    )


# ---------------------------------------------------------------------- shards
def shard_name(k: int) -> str:
    return f"shard_{k:05d}.h5"


def shard_range(config: GenerationConfig, k: int) -> range:
    return range(k * config.shard_size, min((k + 1) * config.shard_size, config.scenes))


def _pad(a: np.ndarray, shape: tuple[int, ...], fill: float | bool = 0) -> np.ndarray:
    out = np.full(shape, fill, dtype=a.dtype)
    out[tuple(slice(0, s) for s in a.shape)] = a
    return out


def write_shard(path: Path, records: Sequence[SceneRecord], config: GenerationConfig, k: int) -> None:
    """Write ``records`` to ``path`` atomically (a ``.partial`` file renamed when complete)."""
    m = MAX_OBJECTS
    s = len(records)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.partial")  # one per writer (Ray actors)
    with h5py.File(tmp, "w") as f:
        f.attrs.update(format=FORMAT, version=VERSION, shard=k, count=s,
                       config=json.dumps(config.to_dict(), sort_keys=True))

        def put(name: str, data: np.ndarray, image: bool = False) -> None:
            kw = dict(compression="gzip", compression_opts=4, chunks=(1, *data.shape[1:])) if image else {}
            f.create_dataset(name, data=data, **kw)

        put("index", np.array([r.plan.index for r in records], dtype=np.int64))
        put("reset_seed", np.array([r.plan.reset_seed for r in records], dtype=np.int64))
        put("prestack_prob", np.array([r.plan.prestack_prob for r in records], dtype=np.float32))
        put("num_objects", np.array([r.num_objects for r in records], dtype=np.int8))
        put("names", np.array([_pad(np.array(r.names, dtype="S8"), (m,), b"") for r in records]))
        put("model_ids", np.array([_pad(np.array(r.model_ids, dtype="S32"), (m,), b"") for r in records]))
        put("rgb", np.stack([r.rgb for r in records]), image=True)
        put("depth_mm", np.stack([r.depth_mm for r in records]), image=True)
        put("instance", np.stack([r.instance for r in records]), image=True)
        put("intrinsics", np.stack([r.intrinsics for r in records]))
        put("cam2world", np.stack([r.cam2world for r in records]))
        put("boxes", np.stack([_pad(r.boxes, (m, 4)) for r in records]).astype(np.float32))
        put("pixels", np.stack([_pad(r.pixels, (m,)) for r in records]).astype(np.int32))
        put("points", np.stack([_pad(r.points, (m, 3), np.nan) for r in records]).astype(np.float32))
        put("aabb_lo", np.stack([_pad(r.aabb_lo, (m, 3)) for r in records]).astype(np.float32))
        put("aabb_hi", np.stack([_pad(r.aabb_hi, (m, 3)) for r in records]).astype(np.float32))
        vlen = h5py.vlen_dtype(np.float32)  # the arm's point count varies with its pose
        for name, get in (("robot_points", lambda b: b.points), ("robot_qpos", lambda b: b.qpos)):
            column = f.create_dataset(name, (s,), dtype=vlen)
            for i, r in enumerate(records):
                column[i] = np.asarray(get(r.robot), dtype=np.float32).reshape(-1)
        put("robot_spacing", np.array([r.robot.spacing for r in records], dtype=np.float32))
        for rel, key in LABEL_KEYS.items():
            shape = (m,) if rel.arity == 1 else (m, m)
            put(key, np.stack([_pad(r.labels[rel], shape, False) for r in records]))
    os.replace(tmp, path)


def shard_is_complete(path: Path, config: GenerationConfig, k: int) -> bool:
    """A finished shard of this very config (a different or broken file is not)."""
    if not path.is_file():
        return False
    try:
        with h5py.File(path, "r") as f:
            same = json.loads(f.attrs["config"]) == config.to_dict()
            count = int(f.attrs["count"])
    except (OSError, KeyError, ValueError):
        return False
    return same and count == len(shard_range(config, k))


# ---------------------------------------------------------------------- generation
def _manifest(config: GenerationConfig, complete: bool, stats: dict | None = None) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "complete": complete,
        "config": config.to_dict(),
        "env": {"id": ENV_ID, "goal_template": GOAL_TEMPLATE, "robot": "panda",
                "camera": SCENE_CAMERA},
        "shards": [
            {"file": shard_name(k), "first": shard_range(config, k).start,
             "count": len(shard_range(config, k))}
            for k in range(config.num_shards)
        ],
        "splits": split_indices(config),
        "stats": stats or {},
    }


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def _check_existing(out: Path, config: GenerationConfig) -> None:
    path = out / MANIFEST
    if not path.is_file():
        return
    try:
        old = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}); delete it or use another --out") from None
    if old.get("format") != FORMAT or old.get("config") != config.to_dict():
        raise ValueError(
            f"{out} holds a dataset made with different settings {old.get('config')}; "
            f"resuming needs the same settings {config.to_dict()} (or another --out)"
        )


def make_env(config: GenerationConfig) -> Any:
    """The env of ``config``'s world (``obs_mode="none"``: capture renders)."""
    return tasks_config.make_env(config.world(), obs_mode="none")


@dataclass(frozen=True)
class GenerationReport:
    rendered: int
    skipped_shards: int
    seconds: float

    @property
    def scenes_per_second(self) -> float:
        return self.rendered / self.seconds if self.seconds > 0 else float("nan")


def render_shard(env: Any, config: GenerationConfig, out: Path, k: int,
                 advance: Callable[[int], None] = lambda n: None) -> None:
    """Render shard ``k`` into ``out`` (written atomically), ``advance(1)`` per scene."""
    records = []
    for i in shard_range(config, k):
        records.append(render_scene(env, plan_scene(config, i), config.min_pixels))
        advance(1)
    write_shard(out / shard_name(k), records, config, k)


ShardRunner = Callable[[GenerationConfig, Path, list[int], Callable[[int], None]], None]
"""Renders shards ``todo`` into ``out`` calling ``advance(n)`` for n more scenes: here, or
on Ray actors (:func:`nesy_maniskill.jobs.ray.data_ray.ray_shard_runner`)."""


def render_here(config: GenerationConfig, out: Path, todo: list[int],
                advance: Callable[[int], None]) -> None:
    """The default :data:`ShardRunner`: one env in this process."""
    env = make_env(config)
    try:
        for k in todo:
            render_shard(env, config, out, k, advance)
    finally:
        env.close()


def generate(config: GenerationConfig, out: str | Path, progress: bool = True,
             shards: ShardRunner = render_here) -> GenerationReport:
    """Render every missing shard of ``config`` into ``out`` and write the manifest."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_existing(out, config)
    _write_json(out / MANIFEST, _manifest(config, complete=False))
    todo = [k for k in range(config.num_shards)
            if not shard_is_complete(out / shard_name(k), config, k)]
    total = sum(len(shard_range(config, k)) for k in todo)
    t0 = time.perf_counter()
    rendered = 0
    if todo:
        with tqdm(total=total, unit="scene", disable=not progress, desc="generate-data") as bar:
            def advance(n: int) -> None:
                nonlocal rendered
                rendered += n
                bar.update(n)

            shards(config, out, todo, advance)
    seconds = time.perf_counter() - t0
    _write_json(out / MANIFEST, _manifest(config, complete=True, stats=dataset_stats(out, config)))
    return GenerationReport(rendered, config.num_shards - len(todo), seconds)


def dataset_stats(out: Path, config: GenerationConfig) -> dict[str, Any]:
    """Realised balance: scenes per object count, share of scenes with On, label rates."""
    n_obj, has_on, positives, atoms = [], [], {k: 0 for k in LABEL_KEYS.values()}, {}
    for k in range(config.num_shards):
        with h5py.File(out / shard_name(k), "r") as f:
            n = f["num_objects"][:].astype(int)
            on = f["on"][:]
            n_obj.append(n)
            has_on.append(on.reshape(len(n), -1).any(1))
            for rel, key in LABEL_KEYS.items():
                positives[key] += int(f[key][:].sum())
                atoms[key] = atoms.get(key, 0) + int(
                    sum(m if rel.arity == 1 else m * (m - 1) for m in n)
                )
    n_all, on_all = np.concatenate(n_obj), np.concatenate(has_on)
    small = n_all <= 4
    return {
        "scenes_per_object_count": {str(c): int((n_all == c).sum()) for c in range(MIN_OBJECTS, MAX_OBJECTS + 1)},
        "share_with_on": float(on_all.mean()),
        "share_with_on_3_4_objects": float(on_all[small].mean()) if small.any() else None,
        "positive_rate": {key: positives[key] / max(atoms[key], 1) for key in positives},
    }
