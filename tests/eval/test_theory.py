"""Theory measurements against hand-computed values and known synthetic data."""

import dataclasses
import math

import numpy as np
import pytest
from episode_fns import stored_protocol

from nesy_maniskill.eval import theory
from nesy_maniskill.eval.stats import wilson
from nesy_maniskill.eval.store import EpisodeRow


def _row(policy, decisions, success=True, plan_ms=None, name="nesy"):
    return EpisodeRow(
        task="simple_stack", robot="panda", policy=policy, policy_name=name, trial=0, seed=0,
        success=success, actions=len(decisions), info_actions=0,
        plan_ms=plan_ms if plan_ms is not None else [d.get("plan_ms", 0.0) for d in decisions],
        perception_ms=[], wall_s=0.0, failure=None, error=None, versions={}, config_hash="h",
        decisions=decisions, spec={},
    )


def _dec(action, u, outcome="ok", info=None):
    return {"action": action, "uncertainty": u, "outcome": outcome, "plan_ms": 1.0, "info": info or {}}


def test_reduction_fit_recovers_a_known_alpha():
    alpha = 0.4
    rows = []
    for u0 in (0.9, 0.6, 0.3):
        u = [u0 * (1 - alpha) ** k for k in range(3)]
        rows.append(_row("nesy", [_dec("look_closer(o1)", u[0]), _dec("look_closer(o1)", u[1]),
                                  _dec("pick(o1)", u[2]), _dec(None, 0.0, outcome=None)]))
    pairs = theory.reduction_pairs(rows)
    assert len(pairs) == 6  # pick is not an information action
    fit = theory.fit_reduction(pairs)
    assert fit.alpha == pytest.approx(alpha)
    assert fit.r2 == pytest.approx(1.0)
    assert fit.per_action["look_closer"]["pairs"] == 6


def test_failed_information_actions_are_not_pairs():
    rows = [_row("nesy", [_dec("look_closer(o1)", 0.5, outcome="unreachable"), _dec("pick(o1)", 0.5)])]
    assert theory.reduction_pairs(rows) == []
    assert theory.fit_reduction([]) is None


def test_k_star_by_hand():
    # 0.8 * 0.5^k <= 0.3  ->  k >= log(0.375)/log(0.5) = 1.415  ->  2
    assert theory.k_star(0.8, 0.3, 0.5) == 2
    assert theory.k_star(0.2, 0.3, 0.5) == 0
    assert theory.k_star(0.8, 0.1, 0.5) == math.ceil(math.log(0.125) / math.log(0.5))
    with pytest.raises(ValueError, match="0 < alpha < 1"):
        theory.k_star(0.8, 0.1, 1.0)


def test_gathering_phases_count_runs_of_information_actions():
    rows = [_row("nesy", [_dec("look_closer(o1)", 0.8), _dec("push_obstacle(o2, o1)", 0.5), _dec("pick(o1)", 0.2),
                          _dec("look_closer(o3)", 0.4), _dec(None, 0.1, outcome=None)])]
    phases = theory.gathering_phases(rows, {"nesy": 0.7})
    assert [(p["u0"], p["observed"]) for p in phases] == [(0.8, 2), (0.4, 1)]
    assert all(p["eps"] == pytest.approx(0.3) for p in phases)
    conv = theory.convergence(phases, 0.5)
    assert conv["points"] == [[2, 2], [1, 1]] and conv["within_bound"] == 1.0


def test_sweep_fit_recovers_the_generating_curves_and_the_ratio_optimum():
    a, b, c, d = 0.9, 6.0, 0.2, 1.5
    taus = [0.5, 0.6, 0.7, 0.8, 0.9]
    points = [{"tau": t, "success": a * (1 - math.exp(-b * t)), "plan_s": c + d * t, "episodes": 10} for t in taus]
    fit = theory.fit_sweep(points)
    assert fit["a"] == pytest.approx(a, rel=1e-3) and fit["b"] == pytest.approx(b, rel=1e-3)
    assert fit["c"] == pytest.approx(c) and fit["d"] == pytest.approx(d)
    grid = np.linspace(0.5, 0.9, 4001)
    ratio = a * (1 - np.exp(-b * grid)) / (c + d * grid)
    assert fit["tau_opt"] == pytest.approx(grid[np.argmax(ratio)], abs=1e-3)


def test_sweep_points_come_from_protocol_labels():
    protocol = stored_protocol([{"name": "nesy", "label": f"t{k}", "settings": {"tau_plan": t}}
                                for k, t in enumerate((0.5, 0.7, 0.9))])
    rows = [_row(f"t{k}", [_dec("pick(o1)", 0.1)], success=k > 0, plan_ms=[100.0 * (k + 1)]) for k in range(3)]
    points = theory.sweep_points(rows, theory._tau_of(protocol))
    assert [(p["tau"], p["success"], p["plan_s"]) for p in points] == [(0.5, 0.0, 0.1), (0.7, 1.0, 0.2), (0.9, 1.0, 0.3)]


def test_mrf_energy_from_decision_records():
    info = [{"mrf_energy_before": 3.0, "mrf_energy_after": 1.0}, {"mrf_energy_before": 2.0, "mrf_energy_after": 2.0}]
    rows = [_row("nesy", [_dec("pick(o1)", 0.1, info=info[0]), _dec(None, 0.0, outcome=None, info=info[1])])]
    got = theory.mrf_energy(rows)
    assert got["mean_decrease"] == pytest.approx(1.0) and got["share_decreased"] == 0.5
    assert theory.mrf_energy([_row("nesy", [_dec("pick(o1)", 0.1)])]) is None


def test_measure_says_what_is_missing():
    result = theory.measure([], None)
    assert all("missing" in result[k] for k in ("reduction", "convergence", "sweep", "mrf"))
    assert len(theory.findings(result)) == 4


def test_figures_drawn_for_every_measurement_the_rows_allow(tmp_path):
    protocol = stored_protocol([{"name": "nesy", "label": f"t{k}", "settings": {"tau_plan": t}}
                                for k, t in enumerate((0.5, 0.6, 0.7, 0.8, 0.9))])
    rows = []
    for k in range(5):
        for seed in range(4):
            decisions = [_dec("look_closer(o1)", 0.8), _dec("look_closer(o1)", 0.5), _dec("pick(o1)", 0.3),
                         _dec(None, 0.1, outcome=None)]
            rows.append(_row(f"t{k}", decisions, success=seed <= k, plan_ms=[50.0 * (k + 1)] * 4))
    result = theory.measure(rows, protocol)
    made = theory.figures(result, tmp_path)
    assert [name for name, _ in made] == ["theory_reduction.png", "theory_convergence.png", "theory_sweep.png"]
    assert all((tmp_path / name).stat().st_size > 1000 for name, _ in made)
    assert "tau_opt" in result["sweep"]["groups"][0]["fit"]


TUNING = stored_protocol([
    {"name": "nesy", "label": "paper-tau0.73", "settings": {"tau_plan": 0.73, "belief_memory": 0.0}},
    *({"name": "nesy", "label": f"mem-tau{t}", "settings": {"tau_plan": t, "belief_memory": 0.5}} for t in (0.55, 0.65, 0.73, 0.8)),
    {"name": "nesy", "label": "mem-tau0.73-r1", "settings": {"tau_plan": 0.73, "belief_memory": 0.5, "max_retries": 1}},
    {"name": "nesy-noinfo", "label": "noinfo", "settings": {"tau_plan": 0.7}},
])


def test_sweep_of_a_tuning_protocol_ignores_the_other_entries_and_reports_the_best_tau():
    success = {"mem-tau0.55": [1, 1, 1, 0], "mem-tau0.65": [1, 1, 1, 1], "mem-tau0.73": [1, 0, 1, 0], "mem-tau0.8": [0, 0, 1, 0],
               "paper-tau0.73": [0, 0, 0, 0], "mem-tau0.73-r1": [0, 0, 0, 0], "noinfo": [1, 1, 1, 1]}
    rows = [_row(lbl, [_dec("pick(o1)", 0.1)], success=bool(s), plan_ms=[100.0])
            for lbl, wins in success.items() for s in wins]
    rows += [dataclasses.replace(_row("mem-tau0.8", [_dec("pick(o1)", 0.1)], success=True, plan_ms=[100.0]), task="clear_stack")]
    result = theory.measure(rows, TUNING)
    (group,) = result["sweep"]["groups"]
    assert group["group"] == "nesy (belief_memory=0.5, max_retries unset)"
    assert [(p["tau"], p["episodes"], p["success"]) for p in group["points"]] == [
        (0.55, 4, 0.75), (0.65, 4, 1.0), (0.73, 4, 0.5), (0.8, 5, 0.4)]
    assert group["points"][0]["ci95"] == pytest.approx(list(wilson(3, 4)))
    best = {b["scope"]: b for b in group["best"]}
    assert best["pooled"]["best"] == [0.65] and best["simple_stack"]["best"] == [0.65]
    assert best["clear_stack"]["best"] == [0.8] and best["clear_stack"]["rates"][0]["n"] == 1
    assert result["sweep"]["paper"]["claimed"] == 0.73 and result["sweep"]["paper"]["closed_form"] == 0.21
    line = next(t for t in theory.findings(result) if t.startswith("tau_plan sweep"))
    assert "pooled: tau 0.65 at 100 % [51, 100] (n=4), 0.73 at 50 % [15, 85] (n=4)" in line
    assert "The paper claims 0.73; its closed form gives 0.21" in line


def test_two_sweep_groups_get_their_own_figures(tmp_path):
    protocol = stored_protocol([{"name": "nesy", "label": f"m{m}-t{t}", "settings": {"tau_plan": t, "belief_memory": m}}
                                for m in (0.0, 0.5) for t in (0.5, 0.7, 0.9)])
    rows = [_row(f"m{m}-t{t}", [_dec("pick(o1)", 0.1)], success=seed <= k, plan_ms=[50.0 * (k + 1)])
            for m in (0.0, 0.5) for k, t in enumerate((0.5, 0.7, 0.9)) for seed in range(3)]
    result = theory.measure(rows, protocol)
    assert [len(g["points"]) for g in result["sweep"]["groups"]] == [3, 3]
    made = theory.figures(result, tmp_path)
    assert [name for name, _ in made] == ["theory_sweep.png", "theory_sweep_2.png"]
    assert "belief_memory=0.5" in made[1][1]


def test_a_sweep_of_another_setting_is_measured_on_that_setting_without_the_papers_tau(tmp_path):
    """tau_plan is only what eval/theory.yaml varies: a POMCP protocol varying exploration_const
    (and tau_plan nowhere) gets its sweep fitted against exploration_const, named so, and no
    paper comparison, which is about tau_plan."""
    consts = (25.0, 50.0, 100.0)
    protocol = stored_protocol([
        *({"name": "pomcp", "label": f"c{c:g}", "settings": {"exploration_const": c, "max_depth": 30}} for c in consts),
        {"name": "pomcp", "label": "c50-d15", "settings": {"exploration_const": 50.0, "max_depth": 15}},
    ])
    rows = [_row(f"c{c:g}", [_dec("pick(o1)", 0.1)], success=seed <= k, plan_ms=[100.0 * (k + 1)], name="pomcp")
            for k, c in enumerate(consts) for seed in range(3)]
    rows += [_row("c50-d15", [_dec("pick(o1)", 0.1)], success=False, plan_ms=[1.0], name="pomcp")]
    result = theory.measure(rows, protocol)
    sweep = result["sweep"]
    assert sweep["setting"] == "exploration_const" and "paper" not in sweep
    (group,) = sweep["groups"]  # max_depth varies too, but at two values: no fit, and not the axis
    assert group["group"] == "pomcp (max_depth=30)" and group["settings"] == {"max_depth": 30}
    assert [(p["label"], p["tau"], p["success"]) for p in group["points"]] == [
        ("c25", 25.0, 1 / 3), ("c50", 50.0, 2 / 3), ("c100", 100.0, 1.0)]
    line = next(t for t in theory.findings(result) if "sweep" in t)
    assert line.startswith("exploration_const sweep of pomcp (max_depth=30)")
    assert "Measured best exploration_const" in line and "pooled: exploration_const 100.00 at 100 %" in line
    assert "paper" not in line and "tau" not in line
    ((name, caption),) = theory.figures(result, tmp_path)
    assert name == "theory_sweep.png" and caption.startswith("exploration_const sweep of pomcp")


def test_without_a_sweep_the_theory_says_what_it_needs():
    protocol = stored_protocol([{"name": "nesy", "label": "a", "settings": {"tau_plan": 0.7}},
                                {"name": "nesy", "label": "b", "settings": {"tau_plan": 0.8}}])
    result = theory.measure([_row("a", [_dec("pick(o1)", 0.1)]), _row("b", [_dec("pick(o1)", 0.1)])], protocol)
    assert result["sweep"] == {"missing": theory.NO_SWEEP}
    assert "tau_plan sweep: not measured" in theory.findings(result)[2]
