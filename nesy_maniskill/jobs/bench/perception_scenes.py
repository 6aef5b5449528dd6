"""The scenes of ``nesy-maniskill bench perception``: rendering them through the env's
sensor model and translating each with every translator (see :mod:`.perception`).

Every translator reads the same capture: a privileged one as a :class:`PerceptionFrame`
(the env attached only for those that read the simulator), a sensor-only one as the
:class:`SensorFrame` of the same images. Ground truth (poses, segmentation) is read here
only to score: the true state, visibility, the estimates' geometry
(:mod:`~nesy_maniskill.perception.estimate_scores`) and identities.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from nesy_maniskill.jobs.bench.perception_wrist import VIEWPOINTS, WristViewer
from nesy_maniskill.perception.base import SCENE_CAMERA, PerceptionFrame, Translator
from nesy_maniskill.perception.estimate_scores import EstimateScore, score_estimate
from nesy_maniskill.perception.noise import SensorNoise
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.seeding import derive_rng, derive_seed
from nesy_maniskill.symbolic.atoms import RELATIONS, ProbabilisticSymbolicState, SymbolicState
from nesy_maniskill.symbolic.labels import truth_arrays
from nesy_maniskill.tasks.config import DEFAULT_CAMERA_SIZE
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR

BANDS: dict[str, tuple[int, int]] = {"3-4": (3, 4), "5-6": (5, 6), "7-10": (7, 10)}
"""The object-count bands, each filled with ``--scenes`` scenes."""


@dataclasses.dataclass
class Scene:
    band: str
    truth: SymbolicState
    raw: dict[str, ProbabilisticSymbolicState]
    ms: dict[str, float]
    errors: dict[str, list[EstimateScore]]  # translator -> its estimates' geometry scores
    identities: dict[str, tuple[int, int]]  # translator -> (correctly named, reported)
    wrist: dict[str, dict[str, list[EstimateScore]]] = dataclasses.field(default_factory=dict)
    """viewpoint (``look``, ``pregrasp``) -> translator -> the scores of the looked-at
    objects' estimates from their wrist views"""
    wrist_reads: dict[str, dict[str, list[WristRead]]] = dataclasses.field(default_factory=dict)
    """viewpoint -> translator -> how it read each wrist view (time, the atoms it saw)"""


@dataclasses.dataclass(frozen=True, eq=False)
class WristRead:
    """One translator's reading of one wrist view: ``ms`` to translate it, and ``probs``
    with their true ``labels`` for the atoms it saw about the looked-at object (see
    :func:`seen_atoms`)."""

    ms: float
    probs: np.ndarray
    labels: np.ndarray


def seen_atoms(belief: ProbabilisticSymbolicState, truth: SymbolicState, target: str) -> tuple[np.ndarray, np.ndarray]:
    """Probabilities and true labels of the atoms a view saw about ``target``: those with
    ``target`` as an argument whose every argument got an estimate in the view (what a
    view is fused on, :func:`~nesy_maniskill.perception.perceiver.fuse_view`); none when
    ``target`` got none. Unseen objects' 0.5s would only measure what the view missed."""
    seen = np.array([o in belief.estimates for o in belief.objects])
    t = belief.objects.index(target)
    if not seen[t]:
        return np.zeros(0), np.zeros(0, dtype=bool)
    labels = truth_arrays(truth)
    probs, true = [], []
    for rel in RELATIONS:
        p = np.asarray(belief.probs[rel], dtype=np.float64)
        if rel.arity == 1:
            probs.append(p[t : t + 1])
            true.append(labels[rel][t : t + 1])
            continue
        others = seen.copy()
        others[t] = False
        probs += [p[t, others], p[others, t]]
        true += [labels[rel][t, others], labels[rel][others, t]]
    return np.concatenate(probs), np.concatenate(true)


def _make_envs(
    task: str,
    object_set: str,
    sensor: str = DEFAULT_SENSOR,
    domain_randomization: bool = False,
    camera_size: int = DEFAULT_CAMERA_SIZE,
    skills: bool = False,
) -> dict[str, object]:
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    from mani_skill.utils.registration import REGISTERED_ENVS

    import nesy_maniskill  # noqa: F401  (registers the envs)
    from nesy_maniskill.skills.driver import CONTROL_MODE
    from nesy_maniskill.tasks.config import EnvConfig, make_env
    from nesy_maniskill.tasks.scenes import MAX_OBJECTS, GoalTemplate
    from nesy_maniskill.tasks.stacking import TASKS

    envs = {}
    for name in TASKS if task == "mix" else [task]:
        env_cls = REGISTERED_ENVS[TASKS[name]].cls
        n_vars = len(GoalTemplate.parse(env_cls.DEFAULT_GOAL).variables)
        world = EnvConfig(
            task=name, object_set=object_set, num_objects=(max(3, n_vars), MAX_OBJECTS), sensor=sensor,
            domain_randomization=domain_randomization, camera_size=camera_size,
        )
        # the wrist views put the arm where the skills would: their control mode
        control = {"control_mode": CONTROL_MODE} if skills else {}
        envs[name] = make_env(world, obs_mode="none", **control)
    return envs


def _band_of(n: int) -> str | None:
    for name, (lo, hi) in BANDS.items():
        if lo <= n <= hi:
            return name
    return None


def _scores(belief: ProbabilisticSymbolicState, env, vis: dict[str, float]) -> list[EstimateScore]:
    """The geometry scores of every estimate against its object's true box (centre of
    the bounding box, yaw of the pose, catalogue size and shape); an estimate is named
    right when its object's true centre is the nearest of the scene's to it."""
    lo, hi = env.object_boxes()
    centres = (lo + hi) / 2
    names = list(env.object_names)
    poses = env.object_poses()
    out = []
    for name, est in belief.estimates.items():
        k = names.index(name)
        spec = env.object_specs[name]
        rot = poses[name][:3, :3]
        nearest = int(np.argmin(np.linalg.norm(centres - np.asarray(est.position), axis=1)))
        out.append(score_estimate(est, centres[k], float(np.arctan2(rot[1, 0], rot[0, 0])), spec.size,
                                  spec.shape, vis[name], nearest == k))
    return out


def _identities(belief: ProbabilisticSymbolicState, env) -> tuple[int, int]:
    """(correctly named, reported): an estimate names its object correctly when the
    object's true centre is the nearest of all the scene's objects' to the estimate."""
    lo, hi = env.object_boxes()
    centres = (lo + hi) / 2
    names = env.object_names
    reported = [(n, e) for n, e in belief.estimates.items() if n in names]
    correct = sum(
        names[int(np.argmin(np.linalg.norm(centres - np.asarray(e.position), axis=1)))] == n
        for n, e in reported
    )
    return int(correct), len(reported)


def _frames(capture, base, stand_in: SensorNoise, rng) -> tuple[PerceptionFrame, PerceptionFrame, SensorFrame]:
    """One capture as every translator may read it: the privileged frame with the env,
    without it, and the sensor frame of the same (noisy) images; on an exact render the
    stand-in noise is drawn from ``rng``."""
    frame = PerceptionFrame.from_capture(capture, base.object_names, base.object_segmentation_ids(), env=base)
    if capture.sensor.exact:
        frame = stand_in.apply(frame, rng)
    sensed = SensorFrame.from_capture(capture, base.object_names, base.catalogue())
    return frame, dataclasses.replace(frame, env=None), sensed.with_images(rgb=frame.rgb, depth=frame.depth)


def _frame_for(tr: Translator, frames: tuple[PerceptionFrame, PerceptionFrame, SensorFrame]):
    frame, blind, sensed = frames
    return (frame if tr.reads_simulator else blind) if tr.privileged else sensed


def collect(
    args: argparse.Namespace, translators: dict[str, Translator], envs: dict | None = None
) -> tuple[list[Scene], dict]:
    """Render and translate the scenes; returns them and timing totals.

    ``envs`` (task name -> env, e.g. one already built) replaces building them; they
    are then left open. Envs must allow 3-10 objects to fill every band.
    """
    from nesy_maniskill.perception.truth import true_visibility

    t_start = time.perf_counter()
    owned = envs is None
    envs = (
        _make_envs(
            args.task, args.object_set, args.sensor, args.domain_randomization, args.camera_size,
            skills=args.wrist > 0,
        )
        if envs is None
        else envs
    )
    t_built = time.perf_counter()
    # on exact renders (ideal) the wrapper's noise stands in for a sensor; a sensor model brings its own
    stand_in = SensorNoise(args.rgb_noise, args.depth_noise, args.depth_dropout)
    rng = derive_rng(args.seed)  # the sensor noise: the same stream as default_rng(seed)
    wrist_rng = derive_rng(args.seed, "perception-bench-wrist")  # apart: scenes repeat with or without
    viewers: dict[str, WristViewer] = {}
    need = {band: args.scenes for band in BANDS}
    scenes: list[Scene] = []
    counter, resets, ms_reset = 0, 0, 0.0
    warm: set[str] = set()  # envs whose renderer has compiled its shaders (first capture)
    warmup: list[float] = []
    captures: list[float] = []
    names = list(envs)
    fewest = {t: len(e.unwrapped.goal_template.variables) for t, e in envs.items()}
    unfillable = [b for b, (_, hi) in BANDS.items() if hi < min(fewest.values())]
    if unfillable:
        raise ValueError(f"bands {unfillable} need fewer objects than the goals of {names} allow ({fewest})")
    while any(need.values()):
        task = names[counter % len(names)]
        counter += 1
        env = envs[task]
        base = env.unwrapped
        # Each reset asks for a count in the band that lacks the most scenes (among those
        # the task's goal has enough objects for), so no render is wasted on a full band.
        open_bands = [b for b in BANDS if need[b] and BANDS[b][1] >= fewest[task]]
        if not open_bands:
            continue
        band = max(open_bands, key=lambda b: need[b])
        t0 = time.perf_counter()
        env.reset(seed=scene_seed(args.seed, counter), options={"num_objects": BANDS[band]})
        ms_reset += 1000 * (time.perf_counter() - t0)
        resets += 1
        if _band_of(len(base.object_names)) != band:
            raise RuntimeError(f"{task}: asked for {BANDS[band]} objects, got {len(base.object_names)}")
        need[band] -= 1
        first_capture = task not in warm
        warm.add(task)
        t0 = time.perf_counter()
        capture = base.capture((SCENE_CAMERA,))[SCENE_CAMERA]
        (warmup if first_capture else captures).append(time.perf_counter() - t0)
        frames = _frames(capture, base, stand_in, rng)
        truth = base.symbolic_state()
        vis = true_visibility(base, frames[0])
        raw, ms, errors, identities = {}, {}, {}, {}
        for name, tr in translators.items():
            t0 = time.perf_counter()
            raw[name] = tr.translate(_frame_for(tr, frames))
            ms[name] = 1000 * (time.perf_counter() - t0)
            errors[name] = _scores(raw[name], base, vis)
            identities[name] = _identities(raw[name], base)
        wrist = {v: {name: [] for name in translators} for v in VIEWPOINTS}
        reads: dict[str, dict[str, list[WristRead]]] = {v: {name: [] for name in translators} for v in VIEWPOINTS}
        if args.wrist > 0:
            viewer = viewers.setdefault(task, WristViewer(env))
            objects = list(base.object_names)
            for k in range(min(args.wrist, len(objects))):
                target = objects[(counter + k) % len(objects)]
                for viewpoint in VIEWPOINTS:
                    view = viewer.capture(target, viewpoint)
                    if view is None:
                        continue
                    close = _frames(view, base, stand_in, wrist_rng)
                    close_vis = true_visibility(base, close[0])
                    for name, tr in translators.items():
                        t0 = time.perf_counter()
                        seen = tr.translate(_frame_for(tr, close))
                        view_ms = 1000 * (time.perf_counter() - t0)
                        scores = zip(_scores(seen, base, close_vis), seen.estimates, strict=True)
                        wrist[viewpoint][name] += [sc for sc, est in scores if est == target]
                        reads[viewpoint][name].append(WristRead(view_ms, *seen_atoms(seen, truth, target)))
        scenes.append(Scene(band, truth, raw, ms, errors, identities, wrist, reads))
        done = len(scenes)
        if done % 50 == 0:
            print(f"  {done}/{3 * args.scenes} scenes", file=sys.stderr, flush=True)
    if owned:
        for env in envs.values():
            env.close()
    t_end = time.perf_counter()
    # steady state per kept scene: everything after building, less the one-off first
    # captures (shader compilation), spread over the kept scenes
    steady = (t_end - t_built - sum(warmup)) / len(scenes)
    ms_capture = 1000 * float(np.mean(captures)) if captures else float("nan")
    timing = {
        "seconds_total": t_end - t_start,
        "seconds_building_envs": t_built - t_start,
        "seconds_first_captures": sum(warmup),
        "seconds_per_scene": steady,
        "ms_capture": ms_capture,
        "ms_reset": ms_reset / resets,
        "resets": resets,
        "estimated_seconds_for_1000_per_band": (t_built - t_start) + sum(warmup) + 3000 * steady,
    }
    return scenes, timing


def scene_seed(seed: int, counter: int) -> int:
    """The reset seed of the ``counter``-th scene of a run with ``--seed seed`` (any seed >= 0)."""
    return derive_seed(seed, "perception-bench-scene", counter)
