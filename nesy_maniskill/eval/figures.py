"""Report figures (matplotlib, Agg backend: no display needed).

Each function draws one figure from plain data and writes it to ``path``. What data
each needs, and where the report gets it, is decided in :mod:`nesy_maniskill.eval.report`;
nothing here reads a store.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402

from nesy_maniskill.symbolic.atoms import RELATIONS, ProbabilisticSymbolicState, SymbolicState  # noqa: E402
from nesy_maniskill.symbolic.calibration import ece, reliability  # noqa: E402
from nesy_maniskill.symbolic.labels import paired_arrays, truth_arrays  # noqa: E402


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _grouped_axes(tasks: Sequence[str]) -> tuple[Any, list[Any]]:
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks) + 1, 3.8), squeeze=False)
    return fig, list(axes[0])


def grouped_bars(
    cells: Sequence[Mapping[str, Any]],
    value: str,
    low: str | None,
    high: str | None,
    ylabel: str,
    path: Path,
    ylim: tuple[float, float] | None = None,
    log: bool = False,
) -> Path:
    """One panel per task; bars per policy, one colour per robot; optional error bars.

    ``cells`` are summary rows (task, robot, policy and the named numeric fields);
    ``low``/``high`` name fields holding the error bar's ends.
    """
    tasks = list(dict.fromkeys(c["task"] for c in cells))
    robots = list(dict.fromkeys(c["robot"] for c in cells))
    policies = list(dict.fromkeys(c["policy"] for c in cells))
    fig, axes = _grouped_axes(tasks)
    width = 0.8 / max(1, len(robots))
    colours = plt.get_cmap("tab10")
    for ax, task in zip(axes, tasks, strict=True):
        for j, robot in enumerate(robots):
            xs, ys, errs = [], [], [[], []]
            for i, policy in enumerate(policies):
                cell = next((c for c in cells if (c["task"], c["robot"], c["policy"]) == (task, robot, policy)), None)
                if cell is None or cell[value] is None or not np.isfinite(cell[value]):
                    continue
                xs.append(i + (j - (len(robots) - 1) / 2) * width)
                ys.append(cell[value])
                lo = cell[low] if low else None
                hi = cell[high] if high else None
                errs[0].append(max(0.0, cell[value] - lo) if lo is not None and np.isfinite(lo) else 0.0)
                errs[1].append(max(0.0, hi - cell[value]) if hi is not None and np.isfinite(hi) else 0.0)
            if xs:
                ax.bar(xs, ys, width, yerr=errs if low else None, capsize=3, label=robot, color=colours(j))
        ax.set_title(task)
        ax.set_xticks(range(len(policies)), policies, rotation=30, ha="right")
        ax.set_ylabel(ylabel)
        if ylim:
            ax.set_ylim(*ylim)
        if log:
            ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
    axes[-1].legend(title="robot", fontsize=8)
    return _save(fig, path)


def planning_times(samples: Mapping[tuple[str, str], Sequence[float]], path: Path) -> Path:
    """Box plots of per-decision planning time, one panel per task, one box per policy
    (robots pooled), on a log axis; ``samples`` maps (task, policy) to milliseconds."""
    tasks = list(dict.fromkeys(t for t, _ in samples))
    fig, axes = _grouped_axes(tasks)
    for ax, task in zip(axes, tasks, strict=True):
        names = [p for t, p in samples if t == task]
        # a log axis cannot show 0 ms; decisions that fast are drawn at 1 microsecond
        data = [np.maximum(np.asarray(samples[(task, p)], dtype=float), 1e-3) for p in names]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right")
        ax.set_yscale("log")
        ax.set_ylabel("planning time per decision (ms)")
        ax.set_title(task)
        ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


MIN_RELIABILITY_BELIEFS = 20
"""Fewer (belief, truth) pairs than this give a few atoms per probability bin: the curves
would zig-zag between 0 and 1, so the figure says "too few beliefs" instead."""


def reliability_diagram(
    pairs: Sequence[tuple[ProbabilisticSymbolicState, SymbolicState]], path: Path, n_bins: int = 10
) -> Path:
    """Reliability curve per relation over all (belief, truth) pairs, ECE in the legend."""
    if len(pairs) < MIN_RELIABILITY_BELIEFS:
        fig, ax = plt.subplots(figsize=(5, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, f"too few beliefs for a reliability diagram:\n{len(pairs)} "
                f"(at least {MIN_RELIABILITY_BELIEFS} needed)", ha="center", va="center")
        return _save(fig, path)
    arrays = paired_arrays([b for b, _ in pairs], [t for _, t in pairs])
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
    for rel in RELATIONS:
        probs, labels = arrays[rel]
        if probs.size == 0:
            continue
        r = reliability(probs, labels, n_bins)
        full = r.counts > 0
        ax.plot(r.confidence[full], r.accuracy[full], "o-", ms=4,
                label=f"{rel.value} (ECE {ece(probs, labels, n_bins):.3f}, n={probs.size})")
    ax.set_xlabel("predicted probability")
    ax.set_ylabel("fraction true")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    ax.set_title(f"reliability over {len(pairs)} beliefs")
    return _save(fig, path)


def _relation_heatmap(ax: Any, belief: ProbabilisticSymbolicState, rel: Any, truth_arr: Mapping | None) -> Any:
    """One relation's probabilities as a heatmap (rows: first argument); true atoms outlined."""
    names = list(belief.objects)
    p = np.asarray(belief.probs[rel], dtype=float)
    grid = p[None, :] if rel.arity == 1 else p.copy()
    if rel.arity == 2:
        np.fill_diagonal(grid, np.nan)
    im = ax.imshow(grid, vmin=0, vmax=1, cmap="viridis")
    if truth_arr is not None:
        t = truth_arr[rel][None, :] if rel.arity == 1 else truth_arr[rel]
        for r, c in zip(*np.nonzero(t), strict=True):
            ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, ec="red", lw=1.5))
    ax.set_xticks(range(len(names)), names, rotation=90, fontsize=7)
    ax.set_yticks(range(grid.shape[0]), [""] if rel.arity == 1 else names, fontsize=7)
    ax.set_title(rel.value)
    return im


def confidence_heatmaps(
    belief: ProbabilisticSymbolicState, truth: SymbolicState | None, path: Path, title: str
) -> Path:
    """One heatmap per relation of one belief; true atoms (if known) are outlined."""
    names = list(belief.objects)
    truth_arr = truth_arrays(truth) if truth is not None and tuple(truth.objects) == tuple(names) else None
    fig, axes = plt.subplots(1, len(RELATIONS), figsize=(3.2 * len(RELATIONS), 3.6), squeeze=False)
    for ax, rel in zip(axes[0], RELATIONS, strict=True):
        im = _relation_heatmap(ax, belief, rel, truth_arr)
    fig.colorbar(im, ax=list(axes[0]), shrink=0.7, label="P(atom)")
    fig.suptitle(title + ("" if truth_arr is None else "  (red: true in the simulator)"), fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def sweep(
    series: Mapping[str, Sequence[tuple[float, float, float, float]]], xlabel: str, path: Path
) -> Path:
    """Success rate against one setting; ``series`` maps a line's name to
    (setting value, rate, CI low, CI high) points."""
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, points in series.items():
        pts = sorted(points)
        x = [p[0] for p in pts]
        y = np.array([p[1] for p in pts])
        lo = np.array([p[2] for p in pts])
        hi = np.array([p[3] for p in pts])
        ax.errorbar(x, y, yerr=[y - lo, hi - y], marker="o", capsize=3, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _interval_line(ax: Any, points: Sequence[tuple[float, float, float, float]], label: str, colour: Any,
                   scale: float = 1.0, dx: float = 0.0) -> None:
    """One line of (x, value, CI low, CI high) points with its intervals as error bars;
    values scaled by ``scale``, x shifted by ``dx``."""
    pts = sorted(points)
    x = [p[0] + dx for p in pts]
    y, lo, hi = (scale * np.array([p[k] for p in pts]) for k in (1, 2, 3))
    ax.errorbar(x, y, yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)], marker="o", capsize=3, label=label,
                color=colour)


def degradation(
    panels: Mapping[str, Mapping[str, Sequence[tuple[float, float, float, float]]]], path: Path
) -> Path:
    """Success against measured F1: one panel per entry of ``panels`` (its title; three to a
    row), one line per policy of (F1, rate, CI low, CI high) points; a policy keeps its colour."""
    policies = list(dict.fromkeys(p for lines in panels.values() for p in lines))
    colours = plt.get_cmap("tab10")
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, grid = plt.subplots(rows, cols, figsize=(4.2 * cols + 1, 3.8 * rows), squeeze=False)
    axes = list(grid.flat)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax, (title, lines) in zip(axes, panels.items(), strict=False):
        for policy, points in lines.items():
            _interval_line(ax, points, policy, colours(policies.index(policy) % 10))
        ax.set_title(title)
        ax.set_xlabel("measured F1 (first beliefs, threshold 0.5)")
        ax.set_ylabel("success rate")
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def advantage(lines: Mapping[str, Sequence[tuple[float, float, float, float]]], reference: str, path: Path) -> Path:
    """The reference's paired success difference against each baseline (one line each, of
    (F1, diff, CI low, CI high) points, in rates) against measured F1, with the zero line:
    where a line leaves zero is where the reference starts to pay. Lines are dodged sideways
    by 1 % of the F1 range each, so that intervals at one level stay apart."""
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.axhline(0.0, color="black", lw=0.8)
    xs = [p[0] for points in lines.values() for p in points]
    step = 0.01 * ((max(xs) - min(xs)) or 0.1) if xs else 0.0
    for i, (baseline, points) in enumerate(lines.items()):
        _interval_line(ax, points, f"{reference} - {baseline}", colours(i % 10),
                       scale=100.0, dx=(i - (len(lines) - 1) / 2) * step)
    ax.set_xlabel("measured F1 (first beliefs, threshold 0.5)")
    ax.set_ylabel("paired success difference (pp)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def episode_timeline(decisions: Sequence[Mapping[str, Any]], title: str, path: Path) -> Path:
    """The decisions of one episode: belief uncertainty U and planning time per step,
    each step labelled with its action and coloured by its outcome."""
    steps = np.arange(len(decisions))
    u = np.array([np.nan if d.get("uncertainty") is None else d["uncertainty"] for d in decisions], dtype=float)
    ms = np.maximum(np.array([d.get("plan_ms") or 0.0 for d in decisions], dtype=float), 1e-3)
    colour = ["tab:green" if d.get("outcome") == "ok" else "grey" if d.get("outcome") is None else "tab:red"
              for d in decisions]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(6, 0.9 * len(decisions) + 2), 5), sharex=True)
    top.plot(steps, u, "-", color="tab:blue", lw=1)
    top.scatter(steps, u, c=colour, zorder=3)
    top.set_ylabel("uncertainty U")
    top.set_title(title, fontsize=9)
    top.grid(alpha=0.3)
    bottom.bar(steps, ms, color=colour)
    bottom.set_yscale("log")
    bottom.set_ylabel("planning (ms)")
    labels = [d.get("action") or "stop" for d in decisions]
    bottom.set_xticks(steps, labels, rotation=40, ha="right", fontsize=7)
    bottom.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def uncertainty_reduction(pairs: Sequence[Sequence[Any]], alpha: float, r2: float, path: Path) -> Path:
    """U before against U after each information action (``pairs``: (u0, u1, kind)),
    with the fitted line u1 = (1 - alpha) u0 and the no-change diagonal."""
    fig, ax = plt.subplots(figsize=(4.5, 4))
    for kind, marker in zip(("look_closer", "push_obstacle"), "os", strict=True):
        pts = np.array([p[:2] for p in pairs if p[2] == kind], dtype=float).reshape(-1, 2)
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], marker=marker, alpha=0.6, label=kind)
    x = np.linspace(0, max(p[0] for p in pairs), 20)
    ax.plot(x, (1 - alpha) * x, "k-", label=f"(1 - alpha) U, alpha={alpha:.2f}, R2={r2:.2f}")
    ax.plot(x, x, ":", color="grey", label="no change")
    ax.set_xlabel("U before the information action")
    ax.set_ylabel("U after")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def convergence_bound(points: Sequence[Sequence[int]], path: Path) -> Path:
    """Information actions taken per gathering phase against the bound k* (jittered)."""
    pts = np.array(points, dtype=float).reshape(-1, 2)
    fig, ax = plt.subplots(figsize=(4.5, 4))
    jitter = np.random.default_rng(0).uniform(-0.12, 0.12, size=pts.shape)
    ax.scatter(pts[:, 0] + jitter[:, 0], pts[:, 1] + jitter[:, 1], alpha=0.6)
    top = max(1, int(pts.max()))
    ax.plot([0, top], [0, top], "k:", label="observed = k*")
    ax.set_xlabel("bound k*")
    ax.set_ylabel("information actions taken")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fitted_sweep(points: Sequence[Mapping[str, float]], fit: Mapping[str, float], setting: str, path: Path) -> Path:
    """Success and planning time against the swept ``setting`` (the points' ``tau``), with the
    fits S = a(1 - e^{-b x}) and T = c + d x and the S/T optimum when ``fit`` has them."""
    x_at = np.array([p["tau"] for p in points])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(5, 5.5), sharex=True)
    top.plot(x_at, [p["success"] for p in points], "o", label="measured")
    bottom.plot(x_at, [p["plan_s"] for p in points], "o", label="measured")
    if "a" in fit:
        x = np.linspace(x_at.min(), x_at.max(), 50)
        top.plot(x, fit["a"] * (1 - np.exp(-fit["b"] * x)), "-", label=f"a(1-e^(-b x)), R2={fit['r2_success']:.2f}")
        bottom.plot(x, fit["c"] + fit["d"] * x, "-", label=f"c + d x, R2={fit['r2_time']:.2f}")
        for ax in (top, bottom):
            ax.axvline(fit["tau_opt"], color="grey", ls=":", label=f"argmax S/T = {fit['tau_opt']:.2f}")
    top.set_ylabel("success rate")
    bottom.set_ylabel("planning s / episode")
    bottom.set_xlabel(f"x = {setting}")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)


def _label(ax: Any, x: float, y: float, name: str) -> None:
    ax.text(x, y, name, color="white", fontsize=7, va="bottom",
            bbox={"facecolor": "black", "alpha": 0.5, "pad": 1, "lw": 0})


def _depth_title(added_noise: Sequence[float] | None) -> str:
    """The depth panel's title: where the perceiver added its stand-in sensor noise to an
    ideal render (``sensor="ideal"``), say so, since the exact render shows no speckle."""
    if not added_noise or not any(added_noise):
        return "depth"
    _, depth_std, dropout = added_noise
    return (f"depth: ideal render + stand-in sensor noise\n"
            f"({depth_std * 1000:g} mm std, {dropout:.0%} dropped; perception/noise.py)")


def _estimated_boxes(
    ax: Any, estimates: Mapping[str, tuple[Sequence[float], Sequence[float], float]],
    intrinsics: np.ndarray, cam2world: np.ndarray, shape: tuple[int, int],
) -> None:
    """Draw each estimated object (centre, size, yaw about the world's z axis, in metres)
    as the 12 edges of its box projected through the camera (OpenCV convention: z forward)."""
    signs = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    world2cam = np.linalg.inv(np.asarray(cam2world, dtype=np.float64))
    colours = plt.get_cmap("tab10")
    for k, (name, (centre, size, yaw)) in enumerate(sorted(estimates.items())):
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        corners = np.asarray(centre) + (signs * np.asarray(size)) @ rot.T
        cam = corners @ world2cam[:3, :3].T + world2cam[:3, 3]
        if np.any(cam[:, 2] <= 1e-6):
            continue  # behind the camera: not in the picture
        uv = cam @ np.asarray(intrinsics, dtype=np.float64).T
        uv = uv[:, :2] / uv[:, 2:]
        for i, j in edges:
            ax.plot(uv[[i, j], 0], uv[[i, j], 1], color=colours(k % 10), lw=1)
        _label(ax, uv[:, 0].min(), uv[:, 1].min() - 2, name)
    ax.set_xlim(-0.5, shape[1] - 0.5)
    ax.set_ylim(shape[0] - 0.5, -0.5)


def pipeline(
    frame: Mapping[str, Any], belief: ProbabilisticSymbolicState, truth: SymbolicState | None,
    decisions: Sequence[Mapping[str, Any]], title: str, path: Path,
) -> Path:
    """One episode through the pipeline: the scene camera's RGB, depth (with the noise the
    perceiver added, if any) and segmentation with each object's box and name (for a
    sensor-only translator, which sees no segmentation: the boxes it estimated), the first
    belief's On / Clear confidences, and the plan the policy made followed by the actions
    it took (information actions marked)."""
    from nesy_maniskill.symbolic.atoms import Relation

    truth_arr = truth_arrays(truth) if truth is not None and tuple(truth.objects) == tuple(belief.objects) else None
    fig = plt.figure(figsize=(17, 7.5))
    grid = fig.add_gridspec(2, 4, height_ratios=[1, 0.8])
    rgb, depth, inst, names = frame["rgb"], frame["depth"], frame["instance"], frame["names"]
    ax = fig.add_subplot(grid[0, 0])
    ax.imshow(rgb)
    ax.set_title("RGB (scene camera)")
    ax = fig.add_subplot(grid[0, 1])
    shown = np.where(depth > 0, depth, np.nan)
    near = shown[shown < 2.5]  # the table and what stands on it, not the far background
    lo, hi = np.percentile(near, [1, 99]) if near.size else (0.0, 1.0)
    fig.colorbar(ax.imshow(shown, cmap="magma", vmin=lo, vmax=hi), ax=ax, shrink=0.8, label="depth (m)")
    ax.set_title(_depth_title(frame.get("added_noise")), fontsize=9)
    ax = fig.add_subplot(grid[0, 2])
    if inst.any():
        ax.imshow(np.ma.masked_equal(inst, 0), cmap="tab10", interpolation="nearest")
        for k, name in enumerate(names):
            ys, xs = np.nonzero(inst == k + 1)
            if len(xs):
                ax.add_patch(plt.Rectangle((xs.min() - 0.5, ys.min() - 0.5), xs.max() - xs.min() + 1,
                                           ys.max() - ys.min() + 1, fill=False, ec="black", lw=1))
                _label(ax, xs.min(), ys.min() - 2, name)
        ax.set_title("simulator segmentation")
    elif frame.get("estimates") and frame.get("intrinsics") is not None:
        ax.imshow(rgb, alpha=0.6)
        _estimated_boxes(ax, frame["estimates"], frame["intrinsics"], frame["cam2world"], rgb.shape[:2])
        ax.set_title("what the sensor-only translator found\n(its estimated boxes, projected)", fontsize=9)
    else:
        ax.imshow(np.ma.masked_equal(inst, 0), cmap="tab10", interpolation="nearest")
        ax.set_title("no segmentation (sensor-only translator)")
    for a in fig.axes:
        a.set_xticks([])
        a.set_yticks([])
    ax = fig.add_subplot(grid[0, 3])
    im = _relation_heatmap(ax, belief, Relation.ON, truth_arr)
    fig.colorbar(im, ax=ax, shrink=0.8, label="P(On)")
    ax.set_title("belief: On(row, column)")
    ax = fig.add_subplot(grid[1, 0])
    _relation_heatmap(ax, belief, Relation.CLEAR, truth_arr)
    ax.set_title("belief: Clear")
    ax = fig.add_subplot(grid[1, 1:])
    ax.axis("off")
    first = decisions[0].get("info") if decisions else None
    plan = (first or {}).get("plan") or []
    lines = ["plan at the first decision: " + (", ".join(plan) if plan else "(none recorded)"), "", "actions taken:"]
    for k, d in enumerate(decisions):
        action = d.get("action") or "stop"
        info_action = action.split("(")[0] in ("look_closer", "push_obstacle")
        u = d.get("uncertainty")
        lines.append(f"{k:2d}. {'[info] ' if info_action else ''}{action}  ->  {d.get('outcome') or d.get('reason', '')}"
                     + ("" if u is None else f"   (U = {u:.2f})"))
    ax.text(0, 1, "\n".join(lines[:30]), va="top", family="monospace", fontsize=8)
    fig.suptitle(title + ("" if truth_arr is None else "  (red outlines: true in the simulator)"), fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
