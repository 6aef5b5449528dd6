"""Train the ``rgbd`` identity classifier offline on rendered crops.

Scenes are rendered from the stacking envs (3-10 objects per scene of the looks given
by ``--object-set``: the YCB models or their flat-coloured primitive stand-ins, one model
each, :data:`~nesy_maniskill.perception.rgbd.identity.MODEL_PATHS`; a mix of the sensor
models given by ``--sensors``, domain randomization with ``--domain-randomization``);
each frame goes through the run-time pipeline (:func:`nesy_maniskill.perception.rgbd.translator.observe`), so the
classifier is trained on the segments it will meet, mistakes included. This module is
the one place that reads ground truth: a segment is labelled with the catalogue model
of the object owning at least ``--purity`` of its pixels in the simulator's
segmentation, ``none`` when no object owns more than ``1 - purity`` (arm remnants,
table edges), and is skipped otherwise. Scenes are split 70/15/15: the logistic
regression is fitted on the first part, its temperature on the second (minimum NLL),
and accuracy is reported on the third, over all classes and restricted to each
scene's own models (what the translator uses). ``--save-crops`` keeps the labelled
crops, ``--from-crops`` refits on them without rendering::

    python -m nesy_maniskill.jobs.train_identity --scenes 390 --sensors ideal,noisy,stereo --domain-randomization
    python -m nesy_maniskill.jobs.train_identity --object-set primitive --scenes 390 --sensors ideal,noisy,stereo --domain-randomization
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar
from scipy.special import log_softmax

from nesy_maniskill.perception.rgbd.identity import CLASSES, MODEL_PATHS, NONE, IdentityModel
from nesy_maniskill.perception.rgbd.translator import RGBDConfig, observe
from nesy_maniskill.perception.sensing import sensor_frame
from nesy_maniskill.seeding import derive_seed
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR, sensor_model


@dataclass(frozen=True, eq=False)
class Crops:
    """Labelled segment features: ``x`` (M, F), ``y`` (M,) class indices into
    :data:`CLASSES`, ``scene`` (M,) the scene each came from, ``models`` per scene."""

    x: np.ndarray
    y: np.ndarray
    scene: np.ndarray
    models: list[tuple[str, ...]]
    sensor: list[str]


def save_crops(crops: Crops, path: str) -> None:
    width = max(len(m) for m in crops.models)
    models = np.array([list(m) + [""] * (width - len(m)) for m in crops.models])
    np.savez(path, x=crops.x, y=crops.y, scene=crops.scene, models=models, sensor=np.array(crops.sensor))


def load_crops(path: str) -> Crops:
    with np.load(path, allow_pickle=False) as d:
        models = [tuple(str(m) for m in row if m) for row in d["models"]]
        return Crops(d["x"], d["y"], d["scene"], models, [str(v) for v in d["sensor"]])


def label_segments(obs, segmentation: np.ndarray, ids: dict[str, int], specs: dict, purity: float) -> list[int | None]:
    """Class index (into CLASSES) of each observed segment, ``None`` when mixed."""
    by_id = {sid: CLASSES.index(specs[name].model_id) for name, sid in ids.items()}
    out: list[int | None] = []
    for m in obs.segments:
        sids, counts = np.unique(segmentation[m.rows, m.cols], return_counts=True)
        share = dict(zip(sids.tolist(), (counts / counts.sum()).tolist(), strict=True))
        obj = {s: v for s, v in share.items() if s in by_id}
        best = max(obj, key=obj.get) if obj else None
        if best is not None and obj[best] >= purity:
            out.append(by_id[best])
        elif not obj or max(obj.values()) <= 1.0 - purity:
            out.append(CLASSES.index(NONE))
        else:
            out.append(None)
    return out


def _make_env(sensor: str, domain_randomization: bool, object_set: str):
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    from nesy_maniskill.tasks.config import EnvConfig, make_env

    world = EnvConfig(task="simple_stack", object_set=object_set, num_objects=(3, 10), sensor=sensor,
                      domain_randomization=domain_randomization)
    return make_env(world, obs_mode="none")


def render_crops(
    scenes: int, sensors: tuple[str, ...], seed: int, domain_randomization: bool,
    purity: float = 0.8, config: RGBDConfig | None = None, object_set: str = "ycb",
) -> Crops:
    """Render ``scenes`` scenes of ``object_set`` (sensors in turn) and label their segments."""
    config = RGBDConfig() if config is None else config
    xs, ys, sc, models, used = [], [], [], [], []
    # domain randomization goes with the real sensor models, not with exact renders
    envs = {s: _make_env(s, domain_randomization and not sensor_model(s).exact, object_set) for s in sensors}
    try:
        for i in range(scenes):
            sensor = sensors[i % len(sensors)]
            env = envs[sensor]
            env.reset(seed=derive_seed(seed, "rgbd-identity-crops", i))
            base = env.unwrapped
            cap = base.capture(("base_camera",))["base_camera"]
            frame = sensor_frame(env, cap)
            obs = observe(frame, config)
            labels = label_segments(obs, cap.segmentation, base.object_segmentation_ids(), base.object_specs, purity)
            for f, lab in zip(obs.features, labels, strict=True):
                if lab is not None:
                    xs.append(f)
                    ys.append(lab)
                    sc.append(i)
            models.append(tuple(s.model_id for s in frame.catalogue))
            used.append(sensor)
            if (i + 1) % 50 == 0:
                print(f"  {i + 1}/{scenes} scenes, {len(ys)} crops", file=sys.stderr, flush=True)
    finally:
        for env in envs.values():
            env.close()
    return Crops(np.array(xs), np.array(ys, dtype=np.intp), np.array(sc, dtype=np.intp), models, used)


def restricted_accuracy(model: IdentityModel, crops: Crops, mask: np.ndarray) -> float:
    """Accuracy over each crop's own scene models (and ``none``), as the translator uses it."""
    hits = []
    for x, y, s in zip(crops.x[mask], crops.y[mask], crops.scene[mask], strict=True):
        names = crops.models[s]
        p = model.probabilities(x[None], names)[0]
        hits.append((*names, NONE)[int(np.argmax(p))] == CLASSES[y])
    return float(np.mean(hits)) if hits else float("nan")


def _restricted(model: IdentityModel, crops: Crops, mask: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Per crop: raw logits over its scene's models and ``none``, and its label's index."""
    out = []
    z = model.logits(crops.x[mask])
    for zi, y, s in zip(z, crops.y[mask], crops.scene[mask], strict=True):
        names = (*crops.models[s], NONE)
        out.append((zi[[CLASSES.index(m) for m in names]], names.index(CLASSES[y])))
    return out


def fit_temperature(raw: IdentityModel, crops: Crops, mask: np.ndarray) -> tuple[float, float, float]:
    """The temperature of the run-time probabilities (over each scene's models and
    ``none``): the one of least NLL on the held-out crops, but no smaller than the one
    whose mean confidence equals Laplace's estimate of the accuracy, ``(k + 1) / (n + 2)``
    for ``k`` of ``n`` right. With few or no errors among the crops, least NLL alone
    drives the temperature to 0 (certainty that ``n`` crops cannot support)."""
    rows = _restricted(raw, crops, mask)

    def nll(t: float) -> float:
        return float(-np.mean([log_softmax(z / t)[y] for z, y in rows]))

    def confidence(t: float) -> float:
        return float(np.mean([np.exp(log_softmax(z / t).max()) for z, _ in rows]))

    t_nll = float(minimize_scalar(nll, bounds=(1e-3, 100.0), method="bounded").x)
    hits = sum(int(np.argmax(z) == y) for z, y in rows)
    target = (hits + 1) / (len(rows) + 2)
    lo, hi = 1e-3, 100.0
    if confidence(lo) <= target:
        t_floor = lo
    else:
        t_floor = float(brentq(lambda t: confidence(t) - target, lo, hi))
    return max(t_nll, t_floor), t_nll, t_floor


def fit(crops: Crops, seed: int = 0, c: float = 1.0) -> tuple[IdentityModel, dict]:
    """Fit on 70 % of the scenes, the temperature on 15 %, report on the last 15 %."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    n_scenes = len(crops.models)
    order = np.random.default_rng(seed).permutation(n_scenes)
    part = np.empty(n_scenes, dtype=np.intp)
    part[order] = np.minimum(np.arange(n_scenes) * 20 // max(n_scenes, 1), 19)
    split = np.where(part[crops.scene] < 14, 0, np.where(part[crops.scene] < 17, 1, 2))
    train, calib, test = (split == k for k in range(3))
    scaler = StandardScaler().fit(crops.x[train])
    scale = np.where(scaler.scale_ > 1e-9, scaler.scale_, 1.0)
    lr = LogisticRegression(C=c, max_iter=5000).fit((crops.x[train] - scaler.mean_) / scale, crops.y[train])
    coef = np.zeros((len(CLASSES), crops.x.shape[1]))
    intercept = np.full(len(CLASSES), -30.0)  # a class never seen in training: never predicted
    coef[lr.classes_] = lr.coef_
    intercept[lr.classes_] = lr.intercept_
    raw = IdentityModel(scaler.mean_, scale, coef, intercept, 1.0)
    t, t_nll, t_floor = fit_temperature(raw, crops, calib)
    model = IdentityModel(scaler.mean_, scale, coef, intercept, t)
    pred = np.argmax(model.logits(crops.x[test]), axis=1)
    report = {
        "crops": {"train": int(train.sum()), "calibration": int(calib.sum()), "test": int(test.sum())},
        "temperature": t,
        "temperature_min_nll": t_nll,
        "temperature_laplace_floor": t_floor,
        "test_accuracy_all_classes": float(np.mean(pred == crops.y[test])),
        "test_accuracy_episode_models": restricted_accuracy(model, crops, test),
    }
    for sensor in sorted(set(crops.sensor)):
        mask = test & np.isin(crops.scene, [i for i, s in enumerate(crops.sensor) if s == sensor])
        report[f"test_accuracy_episode_models_{sensor}"] = restricted_accuracy(model, crops, mask)
    return model, report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=400)
    parser.add_argument("--sensors", default=DEFAULT_SENSOR, help="comma-separated sensor models, used in turn")
    parser.add_argument("--domain-randomization", action="store_true", help="for the non-ideal sensors")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--purity", type=float, default=0.8)
    parser.add_argument("--C", type=float, default=1.0, help="inverse L2 strength of the regression")
    parser.add_argument("--object-set", choices=tuple(MODEL_PATHS), default="ycb",
                        help="the looks to fit: the YCB models (installed) or their primitive stand-ins")
    parser.add_argument("--out", help="where the model goes (default: the shipped one for --object-set)")
    parser.add_argument("--save-crops", help="also write the labelled crops here (.npz)")
    parser.add_argument("--from-crops", help="refit on crops saved by --save-crops instead of rendering")
    args = parser.parse_args(argv)
    if args.scenes < 20:
        parser.error(f"--scenes must be >= 20 (70/15/15 split by scene), got {args.scenes}")
    if not 0.5 < args.purity <= 1.0:
        parser.error(f"--purity must lie in (0.5, 1], got {args.purity}")
    t0 = time.perf_counter()
    sensors = tuple(s.strip() for s in args.sensors.split(",") if s.strip())
    if args.from_crops:
        crops = load_crops(args.from_crops)
    else:
        crops = render_crops(args.scenes, sensors, args.seed, args.domain_randomization, args.purity,
                             object_set=args.object_set)
    if args.save_crops:
        save_crops(crops, args.save_crops)
    model, report = fit(crops, args.seed, args.C)
    out = args.out or str(MODEL_PATHS[args.object_set])
    model.save(out)
    report.update(object_set=args.object_set, scenes=args.scenes, sensors=list(sensors),
                  seconds=time.perf_counter() - t0, out=out)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
