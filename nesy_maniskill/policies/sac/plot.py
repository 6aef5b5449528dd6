"""The SAC training curve drawn (matplotlib, headless): return and model success per log point."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_curve(meta: dict[str, Any], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = meta["curve"]
    steps = [p["steps"] / 1e6 for p in curve]
    fig, (ax_r, ax_s) = plt.subplots(1, 2, figsize=(11, 4))
    ax_r.plot(steps, [p["return"] for p in curve])
    ax_r.set(xlabel="model steps (millions)", ylabel="mean episode return", title="return per 10k steps")
    ax_s.plot(steps, [p["success"] for p in curve], label="all", color="k")
    for fam in curve[-1]["success_by_family"] if curve else ():
        ax_s.plot(steps, [p["success_by_family"][fam] for p in curve], label=fam, alpha=0.6)
    ax_s.set(xlabel="model steps (millions)", ylabel="model success", ylim=(0, 1),
             title="share of model episodes reaching the goal")
    ax_s.legend(fontsize=8)
    fig.suptitle(f"discrete SAC on the stacking POMDP: {meta['steps']:,} steps, {meta['seconds'] / 60:.0f} min")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
