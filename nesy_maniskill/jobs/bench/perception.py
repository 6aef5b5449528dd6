"""Benchmark: how well each translator reads rendered scenes, and how honest it is.

Fresh scenes are rendered from the stacking tasks (one env per task, ``obs_mode="none"``,
scene camera via ``capture``) through the env's sensor model (``--sensor
ideal|noisy|stereo``, ``--domain-randomization``, ``--camera-size``; at ``ideal`` the
wrapper's default sensor noise is added, as the perceiver does), ``--scenes`` per
object-count band (3-4, 5-6, 7-10 objects; each reset draws its object count in the band
that lacks the most scenes, its reset seed derived from ``--seed`` and the reset's number
by :func:`~nesy_maniskill.jobs.bench.perception_scenes.scene_seed`, away from the small seeds
the tests and the translators' tuning used). Each translator reads the same frames: a
privileged one (``privileged``, printed beside its numbers) the frame with the
simulator's segmentation, a sensor-only one the
:class:`~nesy_maniskill.perception.sensing.SensorFrame` of the same capture. The scenes are split per band into a validation part
(``--calibration-split``) and a test part; on validation a per-relation temperature
calibrator is fitted to the raw translator output and F1-maximising thresholds to the
calibrated, MRF-refined beliefs; everything reported is measured on the test part:

* precision / recall / F1 (micro-averaged over atoms) overall, per relation and per band;
* ECE / MCE / Brier of the final beliefs, and ECE of the MRF-refined beliefs before
  calibration; the mean MRF energy decrease (BP report) of the final beliefs;
* ms per translation (the translator alone, fitting included; capture, with its stereo
  renders, is timed apart);
* the estimates' geometry (``translators.NAME.geometry``, over all scenes: estimates are
  not fitted on the validation part): position error against the true box centres
  (median, p90, max, share within 1 cm; of all estimates and of the objects at least
  90 % visible), the boxes' yaw error modulo their symmetry, the size error of objects
  named right and ``coverage_95``, the share of true centres inside the estimate's 95 %
  region (of the estimates that state a covariance), scored as
  :mod:`~nesy_maniskill.perception.estimate_scores` says; with ``--wrist K`` the same
  block under ``translators.NAME.wrist`` for the looked-at object's estimate from the
  wrist view ``look_closer`` takes of K objects per scene, and under ``wrist_pregrasp``
  from the pre-grasp pose ``pick`` descends from
  (:mod:`~nesy_maniskill.jobs.bench.perception_wrist`), each with its ``ms_per_view``
  and ``seen_atoms``: precision / recall / F1 at 0.5 (a view's own output, before
  calibration and fusion) of the atoms each view saw about its looked-at object
  (:func:`~nesy_maniskill.jobs.bench.perception_scenes.seen_atoms`);
* identity accuracy: the share of the objects a translator reports (gives an estimate
  for) whose estimate lies nearer the named object's true centre than any other object's
  (a sensor-only translator has to name what it found; a privileged one is told).

Runtime on a shared 2-core CPU with software rendering, measured with ``--scenes 6``
beside another job: ~0.2 s per scene with all three translators (capture ~115 ms, one
reset of ~35 ms, translators 15 ms each), plus ~5 s of first-capture shader compilation
per run; every run prints its own estimate for the default ``--scenes 1000``.

    nesy-maniskill bench perception --scenes 30 --json perception.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence

import numpy as np

from nesy_maniskill.jobs.bench.perception_scenes import BANDS, Scene, collect
from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.perception.estimate_scores import VISIBLE, geometry_summary
from nesy_maniskill.perception.registry import (
    available_translators,
    make_translator,
    translator_description,
    translator_settings,
)
from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.symbolic.atoms import RELATIONS
from nesy_maniskill.symbolic.calibration import brier, ece, fit_calibrator, mce
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.mrf import refine
from nesy_maniskill.symbolic.thresholds import Thresholds, fit_thresholds, precision_recall_f1
from nesy_maniskill.tasks.config import DEFAULT_CAMERA_SIZE
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR, available_sensors

PAPER = {"overall": 0.68, "On": 0.52, "LeftOf": 0.68, "CloseTo": 0.58, "Clear": 0.75, "ece": 0.073}
"""The paper's learned translator (F1 per relation, overall F1, ECE), printed for comparison."""
PAPER_RELATIONS = ("On", "LeftOf", "CloseTo", "Clear")


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from nesy_maniskill.registration import TASKS

    p = argparse.ArgumentParser(
        prog="nesy-maniskill bench perception",
        description=plain(__doc__),
        epilog="translators:\n"
        + "\n".join(f"  {n:<12} {translator_description(n)}" for n in available_translators()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenes",
        type=int,
        default=1000,
        help="scenes per object-count band (default 1000: ~11 min on 2 CPU cores, ~0.2 s a scene)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--translators", default="geometric,noisy,oracle", help="comma-separated translator names"
    )
    p.add_argument(
        "--task",
        default="mix",
        choices=["mix", *TASKS],
        help="which task's scenes (mix: round-robin over all three)",
    )
    p.add_argument(
        "--calibration-split",
        type=float,
        default=0.3,
        help="fraction of each band's scenes used to fit calibration and thresholds",
    )
    p.add_argument("--object-set", default="auto", choices=["auto", "ycb", "primitive"])
    p.add_argument(
        "--sensor",
        default=DEFAULT_SENSOR,
        choices=available_sensors(),
        help="the env's sensor model (ideal: rendered images plus the noise below)",
    )
    p.add_argument(
        "--domain-randomization",
        action="store_true",
        help="per-episode lighting and scene-camera pose jitter",
    )
    p.add_argument(
        "--camera-size",
        type=int,
        default=DEFAULT_CAMERA_SIZE,
        help=f"scene camera resolution in pixels (default {DEFAULT_CAMERA_SIZE}; smaller: fewer pixels per object, as farther away)",
    )
    p.add_argument("--rgb-noise", type=float, default=2.0, help="RGB noise std (levels), ideal only")
    p.add_argument("--depth-noise", type=float, default=0.002, help="depth noise std (m), ideal only")
    p.add_argument(
        "--depth-dropout", type=float, default=0.01, help="fraction of depth pixels lost, ideal only"
    )
    p.add_argument(
        "--wrist",
        type=int,
        default=0,
        metavar="K",
        help="also score the wrist views of K objects per scene, where look_closer looks and where pick descends from (default 0: none)",
    )
    p.add_argument("--no-mrf", action="store_true", help="score translator output without the MRF")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    args = p.parse_args(argv)
    if args.camera_size < 32:
        p.error(f"--camera-size must be at least 32 pixels, got {args.camera_size}")
    if args.wrist < 0:
        p.error(f"--wrist must be >= 0, got {args.wrist}")
    if args.scenes < 2:
        p.error("--scenes must be at least 2 (one validation and one test scene per band)")
    if not 0.0 < args.calibration_split < 1.0:
        p.error("--calibration-split must lie strictly between 0 and 1")
    args.translators = [t.strip() for t in args.translators.split(",") if t.strip()]
    unknown = [t for t in args.translators if t not in available_translators()]
    if unknown or not args.translators:
        p.error(f"unknown translator(s) {unknown}; valid choices: {available_translators()}")
    return args


def _split(scenes: list[Scene], fraction: float, seed: int) -> tuple[list[Scene], list[Scene]]:
    rng = derive_rng(seed, "perception-bench-split")
    val, test = [], []
    for band in BANDS:
        members = [s for s in scenes if s.band == band]
        order = rng.permutation(len(members))
        k = min(max(1, int(round(fraction * len(members)))), len(members) - 1)
        val += [members[i] for i in order[:k]]
        test += [members[i] for i in order[k:]]
    return val, test


def _prf_arrays(pred: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    prec, rec, f1 = precision_recall_f1(pred, labels)
    return {"precision": float(prec), "recall": float(rec), "f1": float(f1)}


def _prf(beliefs, truths, thresholds, relations=RELATIONS) -> dict[str, float]:
    data = paired_arrays(beliefs, truths, relations)
    pred = np.concatenate([p > thresholds[rel] for rel, (p, _) in data.items()])
    lab = np.concatenate([y for _, y in data.values()])
    return _prf_arrays(pred, lab)


def _pooled(beliefs, truths) -> tuple[np.ndarray, np.ndarray]:
    data = paired_arrays(beliefs, truths)
    return (
        np.concatenate([p for p, _ in data.values()]),
        np.concatenate([y for _, y in data.values()]),
    )


def _identity_accuracy(counts: list[tuple[int, int]]) -> float:
    reported = sum(n for _, n in counts)
    return sum(c for c, _ in counts) / reported if reported else float("nan")


def evaluate(
    name: str, val: list[Scene], test: list[Scene], use_mrf: bool, privileged: bool = True,
    thresholded: bool = False,
) -> tuple[dict, dict]:
    """The JSON entry of one translator, and extras outside the fixed layout. A
    ``thresholded`` translator's states are scored as they are, at 0.5: no calibration,
    MRF or fitted thresholds (:attr:`~nesy_maniskill.perception.base.Translator.thresholded`)."""
    use_mrf = use_mrf and not thresholded

    def refined(beliefs):
        if not use_mrf:
            return beliefs, []
        out = [refine(b) for b in beliefs]
        return [b for b, _ in out], [r for _, r in out]

    val_truth = [s.truth for s in val]
    test_truth = [s.truth for s in test]
    before, _ = refined([s.raw[name] for s in test])
    if thresholded:
        final_val, final_test, reports = [s.raw[name] for s in val], before, []
        thresholds, calibration = Thresholds(), None  # 0.5 each; scored uncalibrated
    else:
        calibrator = fit_calibrator([s.raw[name] for s in val], val_truth, "temperature")
        final_val, _ = refined([calibrator.apply(s.raw[name]) for s in val])
        final_test, reports = refined([calibrator.apply(s.raw[name]) for s in test])
        thresholds = fit_thresholds(final_val, val_truth)
        calibration = calibrator.to_dict()

    data = paired_arrays(final_test, test_truth)
    per_relation = {}
    for rel, (p, y) in data.items():
        prec, rec, f1 = precision_recall_f1(p > thresholds[rel], y)
        per_relation[rel.value] = {"precision": float(prec), "recall": float(rec), "f1": float(f1)}
    per_band = {}
    for band in BANDS:
        idx = [k for k, s in enumerate(test) if s.band == band]
        per_band[band] = _prf(
            [final_test[k] for k in idx], [test_truth[k] for k in idx], thresholds
        )
    p_final, y_final = _pooled(final_test, test_truth)
    p_before, y_before = _pooled(before, test_truth)
    entry = {
        "overall": _prf(final_test, test_truth, thresholds),
        "per_relation": per_relation,
        "per_object_count": per_band,
        "ece": ece(p_final, y_final),
        "mce": mce(p_final, y_final),
        "brier": brier(p_final, y_final),
        "ece_before_calibration": ece(p_before, y_before),
        "mrf_energy_decrease": float(np.mean([r.energy_decrease for r in reports]))
        if reports
        else 0.0,
        "ms_per_translation": float(np.mean([s.ms[name] for s in val + test])),
        "identity_accuracy": _identity_accuracy([s.identities[name] for s in val + test]),
        "privileged": bool(privileged),
        "geometry": geometry_summary([e for s in val + test for e in s.errors[name]]),
        "wrist": _wrist_block(name, "look", val + test),
        "wrist_pregrasp": _wrist_block(name, "pregrasp", val + test),
    }
    errors = np.array([(e.position_error, e.visibility) for s in val + test for e in s.errors[name]]).reshape(-1, 2)
    visible = errors[errors[:, 1] >= VISIBLE, 0]
    paper_rel = [r for r in RELATIONS if r.value in PAPER_RELATIONS]
    extras = {
        "overall_paper_relations": _prf(final_test, test_truth, thresholds, paper_rel),
        "mce_before_calibration": mce(p_before, y_before),
        "brier_before_calibration": brier(p_before, y_before),
        "mrf_violations_before": float(np.mean([r.violations_before for r in reports]))
        if reports
        else 0.0,
        "mrf_violations_after": float(np.mean([r.violations_after for r in reports]))
        if reports
        else 0.0,
        # what a POMDP observation model needs (its on_false_positive / on_false_negative)
        "confusion_at_half": {
            rel.value: {
                "false_positive": float(np.mean(p[~y] > 0.5)) if (~y).any() else float("nan"),
                "false_negative": float(np.mean(p[y] <= 0.5)) if y.any() else float("nan"),
            }
            for rel, (p, y) in data.items()
        },
        "thresholds": thresholds.to_dict(),
        "calibrator": calibration,
        "position_error_m": _error_summary(errors[:, 0]),
        "position_error_visible_m": _error_summary(visible),
        "estimated_objects": int(len(errors)),
        "n_validation_scenes": len(val),
        "n_test_scenes": len(test),
    }
    return entry, extras


def _wrist_block(name: str, viewpoint: str, scenes: list[Scene]) -> dict:
    """The wrist views' block: the looked-at objects' geometry, ms per view, and the F1
    (at 0.5: a view's own output, before calibration and fusion) of the atoms each view
    saw about its looked-at object (None where it saw none)."""
    reads = [r for s in scenes for r in s.wrist_reads.get(viewpoint, {}).get(name, [])]
    probs = np.concatenate([r.probs for r in reads]) if reads else np.zeros(0)
    labels = np.concatenate([r.labels for r in reads]) if reads else np.zeros(0, dtype=bool)
    return {
        **geometry_summary([e for s in scenes for e in s.wrist.get(viewpoint, {}).get(name, [])]),
        "ms_per_view": float(np.mean([r.ms for r in reads])) if reads else None,
        "seen_atoms": {**_prf_arrays(probs > 0.5, labels), "n": int(labels.size)} if labels.size else None,
    }


def _error_summary(e: np.ndarray) -> dict[str, float | int]:
    if e.size == 0:
        return {"n": 0}
    return {
        "n": int(e.size),
        "mean": float(e.mean()),
        "median": float(np.median(e)),
        "p90": float(np.percentile(e, 90)),
        "within_2cm": float(np.mean(e < 0.02)),
    }


def _table(results: dict, extras: dict) -> str:
    rels = [r.value for r in RELATIONS]
    head = (
        f"{'translator':<12} {'priv':>4} {'F1':>5} {'P':>5} {'R':>5} "
        + " ".join(f"{r:>8}" for r in rels)
        + f" {'3-4':>5} {'5-6':>5} {'7-10':>5} {'ECE':>6} {'ECE0':>6} {'MCE':>5}"
        + f" {'Brier':>6} {'dE_MRF':>7} {'ms':>6} {'pos_err':>8} {'ident':>5}"
    )
    lines = [head, "-" * len(head)]
    for name, r in results.items():
        pe = extras[name]["position_error_m"].get("mean", float("nan"))
        lines.append(
            f"{name:<12} {'yes' if r['privileged'] else 'no':>4} "
            f"{r['overall']['f1']:5.2f} {r['overall']['precision']:5.2f} "
            f"{r['overall']['recall']:5.2f} "
            + " ".join(f"{r['per_relation'][rel]['f1']:8.2f}" for rel in rels)
            + " "
            + " ".join(f"{r['per_object_count'][b]['f1']:5.2f}" for b in BANDS)
            + f" {r['ece']:6.3f} {r['ece_before_calibration']:6.3f} {r['mce']:5.2f}"
            + f" {r['brier']:6.3f} {r['mrf_energy_decrease']:7.2f} {r['ms_per_translation']:6.1f}"
            + f" {pe:8.4f} {r['identity_accuracy']:5.2f}"
        )
    lines.append(
        f"{'paper':<12} {'':>4} {PAPER['overall']:5.2f} {'':>5} {'':>5} "
        + " ".join(f"{PAPER[rel]:8.2f}" if rel in PAPER else f"{'-':>8}" for rel in rels)
        + f" {'':>5} {'':>5} {'':>5} {PAPER['ece']:6.3f}"
        + "   (learned translator; overall over On/LeftOf/CloseTo/Clear)"
    )
    lines.append(_geometry_table(results))
    for name, r in results.items():
        for key, label in (("wrist", "wrist"), ("wrist_pregrasp", "pregrasp")):
            block = r[key]
            if block["ms_per_view"] is not None:
                atoms = block["seen_atoms"]
                f1 = f"{atoms['f1']:.2f} over {atoms['n']} atoms" if atoms else "-"
                lines.append(f"{name} {label}: {block['ms_per_view']:.0f} ms per view; F1 at 0.5 of the atoms it saw about the looked-at object {f1}")
    for name in results:
        o = extras[name]["overall_paper_relations"]
        lines.append(
            f"{name}: F1 over the paper's four relations {o['f1']:.2f}; "
            f"position error of visible objects (>= 90 %): "
            f"{extras[name]['position_error_visible_m'].get('mean', float('nan')):.4f} m"
        )
    return "\n".join(lines)


def _geometry_table(results: dict) -> str:
    """Per translator (and its wrist views, where measured): position error (mm: median /
    p90 / max, share within 1 cm), the same for the objects at least 90 % visible, yaw
    (deg) and size (mm) error medians, and coverage of the 95 % region."""

    def mm(block: dict, key: str) -> str:
        return f"{1000 * block[key]:6.1f}" if key in block else f"{'-':>6}"

    head = (
        f"{'geometry':<16} {'med':>6} {'p90':>6} {'max':>6} {'<1cm':>5} | {'vis med':>7} {'p90':>6} {'<1cm':>5}"
        f" | {'yaw_deg':>7} {'size_mm':>7} {'cov95':>5}"
    )
    lines = ["", head, "-" * len(head)]
    rows = [(name, r["geometry"]) for name, r in results.items()]
    for key, label in (("wrist", "wrist"), ("wrist_pregrasp", "pregrasp")):
        rows += [(f"{name} {label}", r[key]) for name, r in results.items() if r[key]["position_error_m"]["n"]]
    for name, g in rows:
        pos, vis = g["position_error_m"], g["visible_position_error_m"]
        yaw, size = g["yaw_error_deg"], g["size_error_m"]
        cov = g["coverage_95"]
        lines.append(
            f"{name:<16} {mm(pos, 'median')} {mm(pos, 'p90')} {mm(pos, 'max')} {pos.get('within_1cm', float('nan')):5.2f}"
            f" | {mm(vis, 'median'):>7} {mm(vis, 'p90')} {vis.get('within_1cm', float('nan')):5.2f}"
            f" | {yaw.get('median', float('nan')):7.1f} {mm(size, 'median'):>7} "
            + (f"{cov:5.2f}" if cov is not None else f"{'-':>5}")
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None, envs: dict | None = None) -> int:
    """Run the benchmark; ``envs`` as in :func:`collect` (tests pass a shared env)."""
    args = _parse(argv)
    # translators with random parts (noisy) are seeded from --seed, so runs repeat
    translators = {
        name: make_translator(
            name, **({"seed": args.seed} if "seed" in translator_settings(name) else {})
        )
        for name in args.translators
    }
    scenes, timing = collect(args, translators, envs)
    val, test = _split(scenes, args.calibration_split, args.seed)
    results, extras = {}, {}
    t0 = time.perf_counter()
    for name in translators:
        results[name], extras[name] = evaluate(
            name, val, test, not args.no_mrf, translators[name].privileged,
            translators[name].thresholded,
        )
    timing["seconds_evaluating"] = time.perf_counter() - t0
    timing["estimated_seconds_for_1000_per_band"] += (
        timing["seconds_evaluating"] * 3000 / len(scenes)
    )
    print(f"sensor {args.sensor}, domain randomization {'on' if args.domain_randomization else 'off'}; priv: the translator reads the simulator's segmentation or state")
    print(_table(results, extras))
    print(
        f"{len(scenes)} scenes ({len(val)} validation, {len(test)} test), "
        f"{timing['resets']} resets; capture {timing['ms_capture']:.0f} ms, "
        f"reset {timing['ms_reset']:.0f} ms; total {timing['seconds_total']:.0f} s; "
        f"estimated {timing['estimated_seconds_for_1000_per_band'] / 60:.0f} min "
        "for --scenes 1000"
    )
    if args.json:
        settings = {k: v for k, v in vars(args).items() if k != "json"}
        with open(args.json, "w") as fh:
            json.dump(
                {"translators": results, "extras": extras, "timing": timing, "settings": settings},
                fh,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
