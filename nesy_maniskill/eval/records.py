"""Episode results as plain JSON, and the convention for beliefs kept in decision records.

Rows of the results store must outlive the objects that made them: a report is rebuilt
from ``results.sqlite`` alone, in a process that may not have the code version that ran
the episode. So everything an :class:`~nesy_maniskill.eval.episode.EpisodeResult`
carries is turned into JSON here, once, in the worker that ran the episode.

Figures that need the beliefs themselves (the reliability diagram, the per-relation
confidence heatmaps) read them from a decision's ``info``: a runner that puts
``info["belief"]`` (a :class:`ProbabilisticSymbolicState`) and ``info["truth"]`` (the
simulator's :class:`SymbolicState` when the belief was perceived) into a
:class:`~nesy_maniskill.eval.episode.DecisionRecord` gets them stored as::

    {"belief": {"objects": [...], "probs": {"On": [[...]], "Clear": [...], ...}},
     "truth": {"objects": [...], "atoms": ["On(a,b)", ...]}}

and :func:`belief_pairs` reads them back. The first camera frame of chosen episodes is
kept beside the store as a compressed ``.npz`` (:func:`save_frame` / :func:`load_frame`)
for the report's pipeline figure. A ``calibration.json`` in a run folder holds a
list of such ``{"belief", "truth"}`` records for the same figures when the decisions
carry none (e.g. from a perception benchmark run on the same scenes).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nesy_maniskill.symbolic.actions import ActionKind
from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    GroundAtom,
    ObjectEstimate,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)


def belief_to_json(belief: ProbabilisticSymbolicState) -> dict[str, Any]:
    return {
        "objects": list(belief.objects),
        "probs": {rel.value: np.asarray(belief.probs[rel], dtype=float).round(6).tolist() for rel in RELATIONS},
    }


def belief_from_json(data: Mapping[str, Any]) -> ProbabilisticSymbolicState:
    probs = {Relation.parse(name): np.asarray(p, dtype=np.float64) for name, p in data["probs"].items()}
    return ProbabilisticSymbolicState(tuple(data["objects"]), probs)


def state_to_json(state: SymbolicState) -> dict[str, Any]:
    return {"objects": list(state.objects), "atoms": sorted(str(a) for a in state.atoms)}


def state_from_json(data: Mapping[str, Any]) -> SymbolicState:
    return SymbolicState.from_atoms(data["objects"], [GroundAtom.parse(a) for a in data["atoms"]])


def to_jsonable(value: Any) -> Any:
    """``value`` as JSON data: numpy to lists/numbers, NaN/inf to ``None``, beliefs and
    states in the layout above, dataclasses to dicts, anything else to its ``str``."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, ProbabilisticSymbolicState):
        return belief_to_json(value)
    if isinstance(value, SymbolicState):
        return state_to_json(value)
    if isinstance(value, GroundAtom):
        return str(value)
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, Mapping):
        return {str(to_jsonable(k)): to_jsonable(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in value]
    return str(value)


INFO_KINDS: tuple[str, ...] = tuple(k.value for k in ActionKind if k.informative)
"""The stored names of the information actions (``ActionKind.informative``)."""


def json_hash(data: Any) -> str:
    """16 hex digits of the SHA-256 of ``data``'s canonical JSON (sorted keys, no spaces):
    the same data always hashes alike, whatever its key order (protocol config hashes,
    episode spec hashes)."""
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def action_kind(action: str | None) -> str | None:
    """The kind of a stored action string (``"look_closer(o1)"`` -> ``"look_closer"``)."""
    return None if action is None else action.split("(", 1)[0]


def belief_pairs(
    decisions: Iterable[Mapping[str, Any]],
) -> list[tuple[ProbabilisticSymbolicState, SymbolicState]]:
    """The (belief, true state) pairs stored in decision records' ``info`` (see module doc).

    Pairs whose belief and truth name different objects are skipped: the dense arrays
    would compare different atoms.
    """
    out = []
    for decision in decisions:
        info = decision.get("info") or {}
        if not isinstance(info.get("belief"), Mapping) or not isinstance(info.get("truth"), Mapping):
            continue
        belief, truth = belief_from_json(info["belief"]), state_from_json(info["truth"])
        if tuple(belief.objects) == tuple(truth.objects):
            out.append((belief, truth))
    return out


def save_frame(
    frame: Any, path: str | Path, estimates: Mapping[str, ObjectEstimate] | None = None,
    added_noise: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Path:
    """Write the images a translator saw, compactly: RGB, depth in float16 metres, and an
    instance map (0: none, k + 1: ``names[k]``), with the camera's calibration.

    A sensor-only translator's :class:`~nesy_maniskill.perception.sensing.SensorFrame` has
    no segmentation, so its instance map is all 0 rather than one taken from the simulator
    behind the translator's back; the figure draws what the translator found instead, its
    ``estimates`` (each object's centre, size and yaw), projected with the calibration.
    ``added_noise`` is the stand-in sensor noise the perceiver added to an ideal render
    (RGB std in intensity levels, depth std in metres, depth dropout fraction; all 0 where
    the env's own sensor model made the noise), so the figure can say why depth is speckled.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    instance = np.zeros(np.asarray(frame.depth).shape, dtype=np.uint8)
    for k, seg_id in enumerate(getattr(frame, "seg_ids", ())):
        instance[frame.segmentation == seg_id] = k + 1
    found = list((estimates or {}).values())
    boxes = np.array([[*e.position, *e.size, e.yaw] for e in found], dtype=np.float32).reshape(-1, 7)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, rgb=frame.rgb, depth=frame.depth.astype(np.float16), instance=instance,
                        names=np.array(frame.object_names), intrinsics=np.asarray(frame.intrinsics),
                        cam2world=np.asarray(frame.cam2world), estimate_names=np.array([e.name for e in found]),
                        estimate_boxes=boxes, added_noise=np.asarray(added_noise, dtype=np.float64))
    tmp.replace(path)
    return path


def load_frame(path: str | Path) -> dict[str, Any]:
    """``{"rgb", "depth", "instance", "names", "intrinsics", "cam2world", "estimates",
    "added_noise"}`` as written by :func:`save_frame`; ``estimates`` maps a name to its
    ``(centre, size, yaw)``. Frames written before the calibration, estimates and noise
    were kept read back with ``None``, ``{}`` and ``None`` for them."""
    with np.load(path) as data:
        frame = {"rgb": data["rgb"], "depth": data["depth"].astype(np.float32), "instance": data["instance"],
                 "names": tuple(str(n) for n in data["names"]), "intrinsics": None, "cam2world": None,
                 "estimates": {}, "added_noise": None}
        if "estimate_boxes" in data:
            frame["intrinsics"], frame["cam2world"] = data["intrinsics"], data["cam2world"]
            frame["estimates"] = {str(n): (tuple(b[:3]), tuple(b[3:6]), float(b[6]))
                                  for n, b in zip(data["estimate_names"], data["estimate_boxes"], strict=True)}
            frame["added_noise"] = tuple(float(v) for v in data["added_noise"])
    return frame
