"""Success against measured F1 for protocols with sensor levels, on hand-made episodes."""

import json

import pytest
from episode_fns import make_protocol, stored_protocol

from nesy_maniskill.eval import degradation
from nesy_maniskill.eval import report as report_mod
from nesy_maniskill.eval.document import Document
from nesy_maniskill.eval.episode import DecisionRecord, EpisodeResult, Verdict
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.records import belief_from_json, state_from_json
from nesy_maniskill.eval.stats import wilson
from nesy_maniskill.eval.store import EpisodeRow

TRUTH = {"objects": ["a", "b"], "atoms": ["On(a,b)", "Clear(a)", "CloseTo(a,b)", "CloseTo(b,a)"]}
# against TRUTH at 0.5: On(a,b) TP, CloseTo both TP; Clear(a) FN; Clear(b), Touching both FP;
# On(b,a), LeftOf both (0.5 is not above 0.5) TN: TP 3, FP 3, FN 1 -> P 0.5, R 0.75, F1 6/10
POOR = {"objects": ["a", "b"], "probs": {"On": [[0, 0.9], [0.2, 0]], "LeftOf": [[0, 0.5], [0.5, 0]],
                                         "CloseTo": [[0, 1], [1, 0]], "Clear": [0.1, 0.8],
                                         "Touching": [[0, 0.7], [0.7, 0]]}}
GOOD = {"objects": ["a", "b"], "probs": {"On": [[0, 0.9], [0.1, 0]], "LeftOf": [[0, 0.1], [0.1, 0]],
                                         "CloseTo": [[0, 0.9], [0.9, 0]], "Clear": [0.9, 0.1],
                                         "Touching": [[0, 0.1], [0.1, 0]]}}
LEVELS = {"clean": {"sensor": "ideal"}, "poor": {"sensor": "noisy", "camera_size": 112}}


def _row(task, policy, name, success, belief, later=None, seed=0):
    decisions = [{"action": "pick(a)", "outcome": "ok", "info": {"belief": belief, "truth": TRUTH}}]
    decisions += [{"action": "pick(b)", "outcome": "ok", "info": {"belief": later, "truth": TRUTH}}] if later else []
    return EpisodeRow(
        task=task, robot="panda", policy=policy, policy_name=name, trial=seed, seed=seed, success=success,
        actions=1, info_actions=0, plan_ms=[], perception_ms=[], wall_s=0.0, failure=None, error=None,
        versions={}, config_hash="h", decisions=decisions, spec={},
    )


def test_f1_by_hand():
    pair = (belief_from_json(POOR), state_from_json(TRUTH))
    prec, rec, f1, atoms = degradation.measure_f1([pair])
    assert (prec, rec, f1, atoms) == (pytest.approx(0.5), pytest.approx(0.75), pytest.approx(0.6), 10)
    assert degradation.measure_f1([(belief_from_json(GOOD), state_from_json(TRUTH))])[2] == 1.0


def test_level_f1_counts_first_beliefs_of_the_protocols_perceivers_only():
    protocol = make_protocol(policies=["nesy", "oracle", "ltn"], sensor_levels=LEVELS)
    rows = [
        _row("simple_stack@clean", "nesy", "nesy", True, GOOD, later=POOR),  # the later belief is not counted
        _row("simple_stack@poor", "nesy", "nesy", False, POOR, later=GOOD),
        _row("simple_stack@poor", "oracle", "oracle", True, GOOD),  # oracle perception: left out
        _row("simple_stack@poor", "ltn", "ltn", True, GOOD),  # own translator: left out
    ]
    assert degradation.protocol_perceivers(protocol) == (
        ["nesy"], {"oracle": "oracle perception", "ltn": "own translator ltn"})
    quality = {q.level: q for q in degradation.level_quality(rows, protocol)}
    assert quality["clean"].f1 == 1.0 and quality["poor"].f1 == pytest.approx(0.6)
    assert (quality["poor"].beliefs, quality["poor"].atoms, quality["poor"].camera_size) == (1, 10, 112)
    assert quality["poor"].sensor == "noisy" and quality["clean"].camera_size == 224


def test_success_per_level_pooled_and_per_cell_and_the_panels():
    protocol = make_protocol(policies=["nesy"], sensor_levels=LEVELS)
    rows = [_row(f"{task}@{lv}", "nesy", "nesy", lv == "clean" or seed == 0, GOOD if lv == "clean" else POOR, seed=seed)
            for lv in LEVELS for task in ("simple_stack", "clear_stack") for seed in range(2)]
    success = degradation.level_success(rows, protocol)
    index = {(s.level, s.task, s.robot): s for s in success}
    pooled = index[("poor", "all", "all")]
    assert (pooled.successes, pooled.episodes, pooled.ci95) == (2, 4, wilson(2, 4))
    assert index[("poor", "clear_stack", "panda")].successes == 1 and index[("clean", "simple_stack", "panda")].rate == 1.0
    panels = degradation.figure_panels(degradation.level_quality(rows, protocol), success)
    assert list(panels) == ["all tasks and robots", "simple_stack / panda", "clear_stack / panda"]
    assert sorted(p[:2] for p in panels["all tasks and robots"]["nesy"]) == [(pytest.approx(0.6), 0.5), (1.0, 1.0)]


def test_paired_comparisons_per_level_pair_within_the_level_with_holm_over_all():
    protocol = make_protocol(policies=["nesy", "nesy-noinfo"], sensor_levels=LEVELS)
    # clean: both succeed on every seed; poor: nesy on every seed, nesy-noinfo on seed 0 only
    rows = [_row(f"{task}@{lv}", label, label, label == "nesy" or lv == "clean" or seed == 0, GOOD, seed=seed)
            for lv in LEVELS for task in ("simple_stack", "clear_stack") for label in ("nesy", "nesy-noinfo")
            for seed in range(4)]
    compared = degradation.level_comparisons(rows, protocol)
    assert [(c.task, c.robot, c.baseline, c.pairs) for c in compared] == [
        ("clean", "all", "nesy-noinfo", 8), ("poor", "all", "nesy-noinfo", 8)]
    clean, poor = compared
    assert (clean.diff, clean.p_mcnemar) == (0.0, 1.0)
    assert poor.diff == pytest.approx(6 / 8) and poor.p_mcnemar == pytest.approx(2 * 0.5**6)  # b 6, c 0
    header, body = degradation.comparison_table(compared)
    assert header[:4] == ["level", "policy", "baseline", "pairs"] and "p Holm" in header
    holm_at = header.index("p Holm")
    assert [row[holm_at] for row in body] == ["1", "0.0625"]  # Holm over both levels' tests
    # one level with one cell still gets its row: the table is per level, not per run
    one_cell = [r for r in rows if r.task == "simple_stack@poor"]
    assert [(c.task, c.pairs) for c in degradation.level_comparisons(one_cell, protocol)] == [("poor", 4)]
    lines = degradation.advantage_lines(degradation.level_quality(rows, protocol), compared)
    assert sorted(p[:2] for p in lines["nesy-noinfo"]) == [(1.0, 0.0), (1.0, pytest.approx(0.75))]


def test_a_stored_protocols_plugin_not_installed_here_is_left_out_of_the_f1_and_said_so():
    """The section reads the run's stored protocol: a plug-in policy since uninstalled keeps its
    label and success rows, and is named, with why, among those the F1 leaves out."""
    protocol = stored_protocol([{"name": "nesy", "label": "nesy"}, {"name": "gone-plugin", "label": "gone"}],
                               sensor_levels=LEVELS)
    rows = [_row("simple_stack@poor", "nesy", "nesy", False, POOR), _row("simple_stack@poor", "gone", "gone-plugin", True, GOOD)]
    assert degradation.protocol_perceivers(protocol) == (["nesy"], {"gone": "not installed here"})
    quality = {q.level: q for q in degradation.level_quality(rows, protocol)}
    assert quality["poor"].f1 == pytest.approx(0.6) and quality["clean"].beliefs == 0
    assert [(s.level, s.policy) for s in degradation.level_success(rows, protocol) if s.task == "all"] == [
        ("poor", "nesy"), ("poor", "gone")]


def test_no_section_without_sensor_levels(tmp_path):
    doc = Document()
    assert degradation.section(doc, [], make_protocol(), tmp_path) == (None, [])
    assert doc.blocks == []


def levelled(request, cache):
    """Episodes whose first belief and success depend on the sensor level (read from the spec)."""
    spec = request.spec
    poor = spec.env.sensor == "noisy"
    success = not poor or spec.seed % 2 == 0
    info = {"belief": belief_from_json(POOR if poor else GOOD), "truth": state_from_json(TRUTH)}
    decisions = (DecisionRecord("pick(a)", "plan", 1.0, 0.2, "ok", info),)
    return EpisodeResult(spec=spec, success=success, actions=1, info_actions=0, plan_ms=(1.0,), perception_ms=(1.0,),
                         wall_s=0.01, failure=None if success else "budget", decisions=decisions,
                         verdict=Verdict(2, 2, True, True, success, success))


def test_report_section_figure_and_summary(tmp_path):
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], policies=["nesy", "oracle"], trials=2,
                      sensor_levels=LEVELS)
    evaluate(p, tmp_path, workers=0, episode_fn=levelled, progress=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    entry = summary["degradation"]
    assert entry["f1_from"] == ["nesy"] and entry["f1_excluded"] == {"oracle": "oracle perception"}
    assert [(lv["level"], lv["beliefs"], lv["f1"]) for lv in entry["levels"]] == [
        ("clean", 2, 1.0), ("poor", 2, pytest.approx(0.6))]
    pooled = {(s["level"], s["policy"]): s["rate"] for s in entry["success"] if s["task"] == "all"}
    assert pooled == {("clean", "nesy"): 1.0, ("clean", "oracle"): 1.0, ("poor", "nesy"): 0.5, ("poor", "oracle"): 0.5}
    assert [(c["level"], c["baseline"], c["pairs"], c["diff"]) for c in entry["comparisons"]] == [
        ("clean", "oracle", 2, 0.0), ("poor", "oracle", 2, 0.0)]
    assert all(c["p_holm"] == 1.0 for c in entry["comparisons"])
    md = (tmp_path / "report.md").read_text()
    assert "## Success against measured perception quality" in md
    assert "### Paired comparisons per level: nesy against each baseline" in md
    assert (tmp_path / "figures" / degradation.ADVANTAGE_FIGURE).stat().st_size > 1000
    assert "| poor | noisy | off | 112 | 0.600 (0.50 / 0.75) | 2 | 50 % [9, 91] (n=2) | 50 % [9, 91] (n=2) |" in md
    assert (tmp_path / "figures" / degradation.FIGURE).stat().st_size > 1000
    assert degradation.FIGURE in report_mod.build_report(tmp_path).figures
