"""The paper's theoretical claims, measured on stored episodes (``nesy-maniskill theory RUN``).

Everything is read from a run folder's results store, so the measurements are of the
real pipeline (rendered scenes, translator, MRF, skills), not of a model of it:

* **Uncertainty reduction per information action.** The paper models the state
  uncertainty after the k-th information action as ``U_{k+1} = U_k (1 - alpha)``. Every
  decision record holds the ``U`` its policy saw, so each successful information action
  gives one pair ``(U_k, U_{k+1})``; ``1 - alpha`` is the least-squares slope through the
  origin and ``R^2`` says how much of the variance of ``U_{k+1}`` the model explains.
* **Convergence bound.** With that alpha, ``U_0 (1 - alpha)^k <= eps`` needs
  ``k* = ceil(log(eps / U_0) / log(1 - alpha))`` actions. Each run of consecutive
  information actions (a gathering phase) starts at its ``U_0``; ``eps = 1 - tau_plan``,
  the uncertainty at which the policy calls an atom certain. ``k*`` is set beside the
  number of information actions the policy actually took there.
* **Sweep.** For a protocol that lists one policy at >= 3 values of a numeric setting with
  otherwise identical settings (the run's sweep axis, :func:`~nesy_maniskill.eval.sweeps.sweep_axis`:
  ``tau_plan`` in ``eval/theory.yaml``; each sweep group of it is measured on its own):
  success ``S(x) = a (1 - exp(-b x))`` and planning time per episode ``T(x) = c + d x``
  are fitted (scipy), and the x maximising ``S/T`` on the swept range is found
  numerically, with the measured best x (highest success, with Wilson intervals, pooled
  and per task). A sweep of ``tau_plan``, the paper's tau, is set beside the paper's
  claimed 0.73 and the 0.21 its closed form gives (:data:`~nesy_maniskill.eval.paper.PAPER_TAU_PLAN`,
  as quoted: the closed form does not follow from the paper's own fit, and its constants
  are not quoted, so it is not recomputed). The JSON keeps the swept value as ``tau``
  (``tau_opt``, ``tau_best_observed``) whatever the setting, and names the setting in
  ``setting`` where it is not the paper's (whose sweep carries ``paper`` instead).
* **MRF energy decrease** of every perception the decisions acted on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nesy_maniskill.eval.paper import PAPER_TAU_PLAN, PAPER_TAU_SETTING, PAPER_TAU_SOURCE
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.records import INFO_KINDS, action_kind
from nesy_maniskill.eval.settings import thaw_settings
from nesy_maniskill.eval.stats import wilson
from nesy_maniskill.eval.store import EpisodeRow
from nesy_maniskill.eval.sweeps import sweep_axis

MIN_SWEEP_VALUES = 3
"""Distinct values of the swept setting a fit of S and T needs."""
NO_SWEEP = (f"needs one policy listed at >= {MIN_SWEEP_VALUES} {PAPER_TAU_SETTING} values (distinct labels) "
            "with otherwise identical settings")
"""What a run without a sweep lacks, said for the paper's setting (any numeric one would do)."""


# ---------------------------------------------------------------------- reduction
@dataclass(frozen=True)
class ReductionFit:
    alpha: float
    r2: float
    pairs: int
    per_action: dict[str, dict[str, float]]  # kind -> {"alpha", "r2", "pairs"}


def reduction_pairs(rows: Sequence[EpisodeRow]) -> list[tuple[float, float, str]]:
    """``(U before, U after, action kind)`` for every successful information action that
    is followed by another decision (which holds the U after it)."""
    out = []
    for r in rows:
        for d, nxt in zip(r.decisions, r.decisions[1:], strict=False):
            kind = action_kind(d.get("action"))
            if kind in INFO_KINDS and d.get("outcome") == "ok":
                u0, u1 = d.get("uncertainty"), nxt.get("uncertainty")
                if u0 is not None and u1 is not None and u0 > 0:
                    out.append((float(u0), float(u1), kind))
    return out


def _fit_slope(u0: np.ndarray, u1: np.ndarray) -> tuple[float, float]:
    """``(alpha, R^2)`` of ``u1 = (1 - alpha) u0`` by least squares through the origin."""
    slope = float(np.dot(u0, u1) / np.dot(u0, u0))
    resid = u1 - slope * u0
    total = float(np.sum((u1 - u1.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / total if total > 0 else float("nan")
    return 1.0 - slope, r2


def fit_reduction(pairs: Sequence[tuple[float, float, str]]) -> ReductionFit | None:
    if len(pairs) < 2:
        return None
    u0 = np.array([p[0] for p in pairs])
    u1 = np.array([p[1] for p in pairs])
    alpha, r2 = _fit_slope(u0, u1)
    per_action = {}
    for kind in INFO_KINDS:
        sel = np.array([p[2] == kind for p in pairs])
        if sel.sum() >= 2:
            a, q = _fit_slope(u0[sel], u1[sel])
            per_action[kind] = {"alpha": a, "r2": q, "pairs": int(sel.sum())}
    return ReductionFit(alpha, r2, len(pairs), per_action)


# ---------------------------------------------------------------------- convergence
def k_star(u0: float, eps: float, alpha: float) -> int:
    """Information actions the model needs to bring ``u0`` to ``eps`` (0 if already there)."""
    if u0 <= eps:
        return 0
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"the bound needs 0 < alpha < 1, got {alpha}")
    return math.ceil(math.log(eps / u0) / math.log(1.0 - alpha))


def gathering_phases(rows: Sequence[EpisodeRow], tau_of: Mapping[str, float]) -> list[dict[str, Any]]:
    """Runs of consecutive information actions: start U, eps, and how many were taken."""
    phases = []
    for r in rows:
        if r.policy not in tau_of:
            continue
        eps = 1.0 - tau_of[r.policy]
        k, u_start = 0, None
        for d in [*r.decisions, {"action": None}]:
            if action_kind(d.get("action")) in INFO_KINDS:
                if k == 0:
                    u_start = d.get("uncertainty")
                k += 1
            elif k:
                if u_start is not None:
                    phases.append({"policy": r.policy, "u0": float(u_start), "eps": eps, "observed": k,
                                   "u_end": d.get("uncertainty")})
                k = 0
    return phases


def convergence(phases: Sequence[dict[str, Any]], alpha: float) -> dict[str, Any] | None:
    if not phases or not 0.0 < alpha < 1.0:
        return None
    ks = np.array([k_star(p["u0"], p["eps"], alpha) for p in phases])
    obs = np.array([p["observed"] for p in phases])
    return {
        "phases": len(phases),
        "mean_k_star": float(ks.mean()),
        "mean_observed": float(obs.mean()),
        "within_bound": float(np.mean(obs <= ks)),
        "points": [[int(a), int(b)] for a, b in zip(ks, obs, strict=True)],
    }


# ---------------------------------------------------------------------- sweep
def _tau_of(protocol: Protocol | None) -> dict[str, float]:
    """Policy label -> tau_plan, for protocol entries that set it (nesy-family policies):
    the convergence bound's eps is 1 - tau_plan, the threshold at which the policy calls an
    atom certain."""
    out = {}
    for e in protocol.policies if protocol else ():
        tau = thaw_settings(e.settings).get(PAPER_TAU_SETTING)
        if isinstance(tau, int | float):
            out[e.label] = float(tau)
    return out


def sweep_points(rows: Sequence[EpisodeRow], taus: Mapping[str, float]) -> list[dict[str, Any]]:
    """Per value ``tau`` of one sweep group (``taus``: label -> the swept setting's value, >= 3
    distinct values): success rate (with its Wilson 95 % interval) and mean planning s per
    episode, over the episodes that ran."""
    if len(set(taus.values())) < MIN_SWEEP_VALUES:
        return []
    out = []
    for lbl in sorted(taus, key=taus.get):
        cell = [r for r in rows if r.policy == lbl and r.error is None]
        if cell:
            wins = sum(r.success for r in cell)
            out.append({
                "policy": cell[0].policy_name, "label": lbl, "tau": taus[lbl], "episodes": len(cell),
                "success": wins / len(cell), "ci95": list(wilson(wins, len(cell))),
                "plan_s": float(np.mean([sum(r.plan_ms) / 1000.0 for r in cell])),
            })
    return out


def best_tau(rows: Sequence[EpisodeRow], taus: Mapping[str, float]) -> list[dict[str, Any]]:
    """The measured best value of a sweep group, pooled and per task (robots pooled): the
    value(s) of highest success over the episodes that ran, with every value's rate and
    Wilson interval."""
    ran = [r for r in rows if r.policy in taus and r.error is None]
    out = []
    for scope in ["pooled", *dict.fromkeys(r.task for r in ran)]:
        by_tau: dict[float, list[bool]] = {}
        for r in ran:
            if scope in ("pooled", r.task):
                by_tau.setdefault(taus[r.policy], []).append(r.success)
        rates = [{"tau": t, "successes": sum(v), "n": len(v), "rate": sum(v) / len(v), "ci95": list(wilson(sum(v), len(v)))}
                 for t, v in sorted(by_tau.items())]
        top = max(p["rate"] for p in rates)
        out.append({"scope": scope, "best": [p["tau"] for p in rates if p["rate"] == top], "rates": rates})
    return out


def sweeps(rows: Sequence[EpisodeRow], protocol: Protocol | None) -> dict[str, Any]:
    """Every sweep group of the run's sweep axis with its points, fit and measured best
    value; a sweep of the paper's tau beside the paper's values, another one with its setting."""
    axis = sweep_axis(protocol, MIN_SWEEP_VALUES)
    found = []
    for g in axis[1] if axis else ():
        points = sweep_points(rows, g.values)
        if points:
            found.append({"group": g.name, "policy": g.policy, "settings": dict(g.settings), "points": points,
                          "fit": fit_sweep(points), "best": best_tau(rows, g.values)})
    if axis is None or not found:
        return {"missing": NO_SWEEP}
    if axis[0] == PAPER_TAU_SETTING:
        return {"groups": found, "paper": {**PAPER_TAU_PLAN, "source": PAPER_TAU_SOURCE}}
    return {"setting": axis[0], "groups": found}


def swept_setting(sweep: Mapping[str, Any]) -> str:
    """The setting a measured sweep (:func:`sweeps`) varies."""
    return sweep.get("setting", PAPER_TAU_SETTING)


def _symbol(setting: str) -> str:
    """How the findings write the swept value: tau for the paper's tau, else the setting's name."""
    return "tau" if setting == PAPER_TAU_SETTING else setting


def fit_sweep(points: Sequence[dict[str, float]]) -> dict[str, Any] | None:
    """S = a (1 - e^{-b x}), T = c + d x, and the x maximising S/T on the swept range (x: the
    points' ``tau``, the swept setting's value)."""
    from scipy.optimize import curve_fit, minimize_scalar
    from scipy.stats import linregress

    if len(points) < 3:
        return None
    tau = np.array([p["tau"] for p in points])
    s = np.array([p["success"] for p in points])
    t = np.array([p["plan_s"] for p in points])

    def sat(x, a, b):
        return a * (1.0 - np.exp(-b * x))

    try:
        (a, b), _ = curve_fit(sat, tau, s, p0=(max(s.max(), 1e-3), 5.0), bounds=([0, 0], [np.inf, 200]), maxfev=20000)
    except RuntimeError as e:  # no convergence: say so rather than invent a fit
        return {"error": f"S(tau) fit failed: {e}"}
    s_hat = sat(tau, a, b)
    s_tot = float(np.sum((s - s.mean()) ** 2))
    r2_s = 1.0 - float(np.sum((s - s_hat) ** 2)) / s_tot if s_tot > 0 else float("nan")
    lin = linregress(tau, t)
    c, d = float(lin.intercept), float(lin.slope)
    lo, hi = float(tau.min()), float(tau.max())

    def neg_ratio(x: float) -> float:
        time = c + d * x
        return -sat(x, a, b) / time if time > 0 else np.inf

    best = minimize_scalar(neg_ratio, bounds=(lo, hi), method="bounded")
    observed = points[int(np.argmax(s / np.maximum(t, 1e-9)))]
    return {
        "a": float(a), "b": float(b), "r2_success": r2_s,
        "c": c, "d": d, "r2_time": float(lin.rvalue**2),
        "tau_opt": float(best.x), "ratio_opt": float(-best.fun),
        "tau_best_observed": observed["tau"],
    }


# ---------------------------------------------------------------------- MRF
def mrf_energy(rows: Sequence[EpisodeRow]) -> dict[str, float] | None:
    before = [d["info"]["mrf_energy_before"] for r in rows for d in r.decisions
              if isinstance(d.get("info"), dict) and "mrf_energy_before" in d["info"]]
    after = [d["info"]["mrf_energy_after"] for r in rows for d in r.decisions
             if isinstance(d.get("info"), dict) and "mrf_energy_after" in d["info"]]
    if not before:
        return None
    dec = np.array(before) - np.array(after)
    return {"perceptions": len(before), "mean_before": float(np.mean(before)), "mean_after": float(np.mean(after)),
            "mean_decrease": float(dec.mean()), "share_decreased": float(np.mean(dec > 0)),
            "share_increased": float(np.mean(dec < 0))}


# ---------------------------------------------------------------------- all of it
def measure(rows: Sequence[EpisodeRow], protocol: Protocol | None) -> dict[str, Any]:
    """Every theory measurement the rows allow; a missing one says what it needs."""
    tau_of = _tau_of(protocol)
    pairs = reduction_pairs(rows)
    fit = fit_reduction(pairs)
    phases = gathering_phases(rows, tau_of)
    return {
        "reduction": asdict(fit) if fit else {"missing": "needs >= 2 successful information actions followed by a decision"},
        "reduction_pairs": [[u0, u1, k] for u0, u1, k in pairs],
        "convergence": (convergence(phases, fit.alpha) if fit else None)
        or {"missing": f"needs a fitted 0 < alpha < 1 and information actions of policies with {PAPER_TAU_SETTING} set"},
        "sweep": sweeps(rows, protocol),
        "mrf": mrf_energy(rows) or {"missing": "needs decisions recorded with the MRF's energies"},
    }


def stored(result: Mapping[str, Any]) -> dict[str, Any]:
    """What ``theory.json`` holds: the measurements without the raw pairs."""
    return {k: v for k, v in result.items() if k != "reduction_pairs"}


def figures(result: Mapping[str, Any], fig_dir: Path) -> list[tuple[str, str]]:
    """Draw the theory figures the result allows; (file name, caption) each."""
    from nesy_maniskill.eval import figures as fig

    made = []
    red = result["reduction"]
    if "alpha" in red:
        fig.uncertainty_reduction(result["reduction_pairs"], red["alpha"], red["r2"], fig_dir / "theory_reduction.png")
        made.append(("theory_reduction.png", "Uncertainty before and after each information action, with the "
                     "fitted U_{k+1} = (1 - alpha) U_k."))
    conv = result["convergence"]
    if "points" in conv:
        fig.convergence_bound(conv["points"], fig_dir / "theory_convergence.png")
        made.append(("theory_convergence.png", "Information actions per gathering phase against the bound k* (jittered)."))
    setting = swept_setting(result["sweep"])
    for k, group in enumerate(result["sweep"].get("groups", [])):
        name = "theory_sweep.png" if k == 0 else f"theory_sweep_{k + 1}.png"
        fig.fitted_sweep(group["points"], group.get("fit") or {}, setting, fig_dir / name)
        made.append((name, f"{setting} sweep of {group['group']}: success and planning time with their fits; "
                     "the dotted line is the S/T optimum."))
    return made


def _best_text(best: Mapping[str, Any], symbol: str, paper_tau: float | None) -> str:
    def rate(p: Mapping[str, Any]) -> str:
        return f"{100 * p['rate']:.0f} % [{100 * p['ci95'][0]:.0f}, {100 * p['ci95'][1]:.0f}] (n={p['n']})"

    top = [p for p in best["rates"] if p["tau"] in best["best"]]
    at_paper = None if paper_tau is None else next(
        (p for p in best["rates"] if math.isclose(p["tau"], paper_tau)), None)
    return (f"{best['scope']}: {symbol} {', '.join(f'{t:.2f}' for t in best['best'])} at {rate(top[0])}"
            + (f", {paper_tau:.2f} at {rate(at_paper)}" if at_paper is not None and at_paper not in top else ""))


def _sweep_finding(group: Mapping[str, Any], sweep: Mapping[str, Any]) -> str:
    """One sentence on one sweep group: points, fits, measured best value (beside the paper's)."""
    setting = swept_setting(sweep)
    x, paper = _symbol(setting), sweep.get("paper")
    fit = group.get("fit") or {}
    pts = ", ".join(f"{p['tau']:.2f}: {100 * p['success']:.0f} % / {p['plan_s']:.2f} s (n={p['episodes']})" for p in group["points"])
    text = f"{setting} sweep of {group['group']} (success / planning s per episode): {pts}. "
    if "a" in fit:
        text += (f"Fits: S = {fit['a']:.3f} (1 - e^(-{fit['b']:.2f} {x})) (R^2 {fit['r2_success']:.2f}); "
                 f"T = {fit['c']:.3f} + {fit['d']:.3f} {x} (R^2 {fit['r2_time']:.2f}); S/T is largest at {x} = "
                 f"{fit['tau_opt']:.3f} on the swept range (best measured S/T: {fit['tau_best_observed']:.2f}). ")
    else:
        text += f"Fits: {(fit or {}).get('error', 'too few points to fit')}. "
    text += (f"Measured best {x} (highest success; Wilson 95 %): "
             + "; ".join(_best_text(b, x, paper and paper["claimed"]) for b in group["best"]) + ".")
    if paper:
        text += (f" The paper claims {paper['claimed']:.2f}; its closed form gives {paper['closed_form']:.2f} "
                 f"({paper['source']}).")
    return text


def findings(result: Mapping[str, Any]) -> list[str]:
    """One sentence per measurement, saying what was found or what it needs."""
    lines = []
    red = result["reduction"]
    if "alpha" in red:
        lines.append(f"Uncertainty reduction: alpha = {red['alpha']:.3f} (R^2 {red['r2']:.3f}) over {red['pairs']} "
                     "information actions" + "".join(
                         f"; {k}: alpha {v['alpha']:.3f} (R^2 {v['r2']:.3f}, n={v['pairs']})" for k, v in red["per_action"].items()) + ".")
    else:
        lines.append(f"Uncertainty reduction: not measured ({red['missing']}).")
    conv = result["convergence"]
    if "phases" in conv:
        lines.append(f"Convergence bound: {conv['phases']} gathering phases; mean k* {conv['mean_k_star']:.2f} against "
                     f"{conv['mean_observed']:.2f} information actions taken; {100 * conv['within_bound']:.0f} % within the bound.")
    else:
        lines.append(f"Convergence bound: not measured ({conv['missing']}).")
    sweep = result["sweep"]
    if "missing" in sweep:
        lines.append(f"{swept_setting(sweep)} sweep: not measured ({sweep['missing']}).")
    for group in sweep.get("groups", []):
        lines.append(_sweep_finding(group, sweep))
    mrf = result["mrf"]
    if "mean_decrease" in mrf:
        lines.append(f"MRF energy: mean {mrf['mean_before']:.3f} before BP, {mrf['mean_after']:.3f} after (decrease "
                     f"{mrf['mean_decrease']:.3f}) over {mrf['perceptions']} perceptions; lower in {100 * mrf['share_decreased']:.0f} %, "
                     f"higher in {100 * mrf['share_increased']:.0f} %.")
    else:
        lines.append(f"MRF energy: not measured ({mrf['missing']}).")
    return lines
