import dataclasses
import json
import shutil
import statistics
from pathlib import Path

import episode_fns
import pytest
from episode_fns import expected_actions, expected_success, make_protocol, stored_protocol

from nesy_maniskill.eval import report as report_mod
from nesy_maniskill.eval import tables
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.paper import PAPER_SUCCESS
from nesy_maniskill.eval.stats import compare_success, wilson
from nesy_maniskill.eval.store import DB_NAME, PROTOCOL_NAME, ResultStore
from nesy_maniskill.jobs.report import main as report_main

ROW_KEYS = ["task", "robot", "policy", "trials", "success_rate", "ci95", "mean_actions", "sd_actions",
            "info_ratio", "plan_ms_median", "plan_ms_p95", "errors"]
COMPARISON_KEYS = ["task", "robot", "policy", "baseline", "diff", "ci95", "p_mcnemar", "p_ttest",
                   "cohens_h", "cohens_d"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One run (with crashes) whose report the tests read; tests that change it copy it."""
    out = tmp_path_factory.mktemp("run")
    evaluate(make_protocol(), out, workers=0, episode_fn=episode_fns.crash_on_seed_1, progress=False)
    return out


def test_summary_json_layout_and_values(run_dir, protocol):
    summary = json.loads((run_dir / "summary.json").read_text())
    assert list(summary) == ["rows", "comparisons", "pooled_comparisons", "protocol", "perception", "versions",
                            "value_of_information"]
    # the protocol's translator (geometric) reads the simulator's segmentation: said beside the numbers
    assert summary["perception"] == "privileged: reads the simulator"
    assert "(privileged: reads the simulator)" in (run_dir / "report.md").read_text()
    assert all(list(r) == ROW_KEYS for r in summary["rows"])
    assert all(list(c) == COMPARISON_KEYS for c in summary["comparisons"])
    assert summary["protocol"] == protocol.to_dict()
    assert set(summary["versions"]) == {"nesy_maniskill", "mani_skill", "sapien", "torch", "numpy", "python", "git_commit"}
    assert len(summary["rows"]) == 8 and len(summary["comparisons"]) == 4

    jobs = {j.key: j.spec for j in protocol.jobs()}
    row = next(r for r in summary["rows"] if (r["task"], r["robot"], r["policy"]) == ("simple_stack", "ur5", "nesy"))
    specs = [s for k, s in jobs.items() if k[:3] == ("simple_stack", "ur5", "nesy")]
    # seed 1 of nesy crashed: a trial and a failure, left out of the action statistics
    wins = sum(expected_success(s) for s in specs if s.seed != 1)
    assert row["trials"] == 3 and row["errors"] == 1
    assert row["success_rate"] == pytest.approx(wins / 3)
    assert row["ci95"] == pytest.approx(list(wilson(wins, 3)))
    ran = [expected_actions(s) for s in specs if s.seed != 1]
    assert row["mean_actions"] == pytest.approx(sum(ran) / 2)
    assert row["info_ratio"] == pytest.approx(2 / sum(ran))  # one info action per nesy episode
    plan = [1.0 + i + s.seed for s in specs if s.seed != 1 for i in range(expected_actions(s))]
    assert row["plan_ms_median"] == pytest.approx(statistics.median(plan))

    comp = next(c for c in summary["comparisons"] if (c["task"], c["robot"]) == ("simple_stack", "ur5"))
    assert (comp["policy"], comp["baseline"]) == ("nesy", "symbolic-threshold")
    seeds = protocol.seeds()
    a = [expected_success(jobs[("simple_stack", "ur5", "nesy", s)]) and s != 1 for s in seeds]
    b = [expected_success(jobs[("simple_stack", "ur5", "symbolic-threshold", s)]) for s in seeds]
    ref = compare_success(a, b)
    assert comp["diff"] == pytest.approx(ref.diff) and comp["ci95"] == pytest.approx(list(ref.ci95))
    assert comp["p_mcnemar"] == pytest.approx(ref.p_mcnemar)


def test_pooled_comparison_pairs_every_cells_seeds(run_dir, protocol):
    summary = json.loads((run_dir / "summary.json").read_text())
    (pooled,) = summary["pooled_comparisons"]
    assert (pooled["task"], pooled["robot"], pooled["policy"], pooled["baseline"]) == (
        "all", "all", "nesy", "symbolic-threshold")
    jobs = {j.key: j.spec for j in protocol.jobs()}
    keys = [(t, r, s) for t in ("simple_stack", "clear_stack") for r in ("panda", "ur5") for s in protocol.seeds()]
    # nesy's seed 1 crashed in every cell: a failure paired with the baseline's result
    a = [expected_success(jobs[(t, r, "nesy", s)]) and s != 1 for t, r, s in keys]
    b = [expected_success(jobs[(t, r, "symbolic-threshold", s)]) for t, r, s in keys]
    ref = compare_success(a, b)
    assert pooled["pairs"] == len(keys) == 12
    assert pooled["diff"] == pytest.approx(ref.diff) and pooled["ci95"] == pytest.approx(list(ref.ci95))
    assert pooled["p_mcnemar"] == pytest.approx(ref.p_mcnemar)
    assert pooled["p_holm"] == pytest.approx(ref.p_mcnemar)  # one comparison: Holm leaves it
    text = (run_dir / "report.md").read_text()
    assert "## Paired comparisons pooled over the cells: nesy against each baseline" in text
    assert "| all | all | nesy | symbolic-threshold | 12 |" in text


def test_a_run_of_one_cell_has_no_pooled_comparison(tmp_path):
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], trials=2)
    evaluate(p, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False)
    assert json.loads((tmp_path / "summary.json").read_text())["pooled_comparisons"] == []
    assert "pooled over the cells" not in (tmp_path / "report.md").read_text()


def test_report_files_and_figures(run_dir):
    figs = sorted(p.name for p in (run_dir / "figures").iterdir())
    assert figs == ["actions.png", "heatmaps.png", "planning.png", "reliability.png", "success.png", "timeline.png"]
    md = (run_dir / "report.md").read_text()
    html = (run_dir / "report.html").read_text()
    for name in figs:
        assert f"(figures/{name})" in md and f'src="figures/{name}"' in html
    assert "Threshold sweep: not drawn" in md  # this protocol sweeps nothing
    assert "scripted crash" in md and "4 crashed" in md
    assert "| simple_stack | nesy | 94 % |" in md  # the paper's number beside ours
    assert "| deep_stack |" not in md  # ... only for the tasks this run ran
    assert html.startswith("<!DOCTYPE html>") and "<table>" in html and "http" not in html


def test_report_rebuilds_from_the_store_alone(run_dir, tmp_path, capsys):
    before = json.loads((run_dir / "summary.json").read_text())
    run_dir = Path(shutil.copytree(run_dir, tmp_path / "copy"))
    for name in ("summary.json", "report.md", "report.html", PROTOCOL_NAME):
        (run_dir / name).unlink()
    for fig in (run_dir / "figures").iterdir():
        fig.unlink()
    assert report_main([str(run_dir)]) == 0
    assert json.loads((run_dir / "summary.json").read_text()) == before
    assert (run_dir / "figures" / "success.png").is_file() and (run_dir / "report.html").is_file()
    out = capsys.readouterr().out
    assert "symbolic-threshold" in out and "report.md" in out


def test_a_variant_only_run_names_its_variant_and_has_no_paper_rows(tmp_path):
    p = make_protocol(tasks=["pairs"], robots=["panda"], trials=2,
                      task_variants={"pairs": {"env": "simple_stack", "goal_template": "On(A,B), On(C,D)"}})
    evaluate(p, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False)
    md = (tmp_path / "report.md").read_text()
    assert "Task pairs is simple_stack with num_objects its default and goal On(A,B), On(C,D)." in md
    assert "Nothing to compare:" in md and "(pairs)" in md and "| simple_stack |" not in md


def test_missing_store_is_a_clear_error(tmp_path, capsys):
    assert report_main([str(tmp_path)]) == 2
    assert "no results store" in capsys.readouterr().err


def test_figures_that_need_data_say_so(tmp_path):
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], trials=2)
    evaluate(p, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False, report=False)
    with ResultStore(tmp_path / DB_NAME) as store:  # strip the beliefs the decisions carried
        for r in store.rows():
            store.add(type(r)(**{**r.__dict__, "decisions": [{**d, "info": {}} for d in r.decisions]}))
    rep = report_mod.build_report(tmp_path)
    assert "reliability.png" not in rep.figures and "heatmaps.png" not in rep.figures
    assert "Reliability diagram and confidence heatmaps: not drawn" in (tmp_path / "report.md").read_text()
    # a calibration file in the run folder supplies them
    belief = {"objects": ["a", "b"], "probs": {"On": [[0, 0.9], [0.2, 0]], "LeftOf": [[0, 0.5], [0.5, 0]],
                                              "CloseTo": [[0, 1], [1, 0]], "Clear": [0.1, 0.8],
                                              "Touching": [[0, 0.7], [0.7, 0]]}}
    truth = {"objects": ["a", "b"], "atoms": ["On(a,b)", "Clear(a)", "CloseTo(a,b)", "CloseTo(b,a)"]}
    (tmp_path / report_mod.CALIBRATION_FILE).write_text(json.dumps([{"belief": belief, "truth": truth}]))
    rep = report_mod.build_report(tmp_path)
    assert {"reliability.png", "heatmaps.png"} <= set(rep.figures)
    assert "from calibration.json" in (tmp_path / "report.md").read_text()


def test_sweep_figure_from_one_policy_at_several_settings(tmp_path):
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], trials=2, policies=[
        {"name": "nesy", "label": "nesy-0.6", "settings": {"tau_plan": 0.6}},
        {"name": "nesy", "label": "nesy-0.8", "settings": {"tau_plan": 0.8}},
    ])
    evaluate(p, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False)
    assert (tmp_path / "figures" / "sweep.png").is_file()
    assert "Success rate against tau_plan" in (tmp_path / "report.md").read_text()
    # no policy labelled nesy: no comparisons, and the report says why
    assert "No comparisons" in (tmp_path / "report.md").read_text()


def test_a_sweep_of_another_setting_is_drawn_and_fitted_against_that_setting(tmp_path):
    """tau_plan is only what the tuning protocols vary: a run varying look_cost (tau_plan
    fixed) gets its sweep figure and its theory fit against look_cost."""
    costs = (0.5, 1.0, 2.0)
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], trials=2, policies=[
        *({"name": "nesy", "label": f"look{c}", "settings": {"look_cost": c, "tau_plan": 0.7}} for c in costs),
        {"name": "nesy", "label": "nesy", "settings": {"look_cost": 1.0, "tau_plan": 0.8}},
    ])
    evaluate(p, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False)
    md = (tmp_path / "report.md").read_text()
    assert "Success rate against look_cost" in md and (tmp_path / "figures" / "sweep.png").is_file()
    assert "look_cost sweep of nesy (tau_plan=0.7) (success / planning s per episode): 0.50:" in md
    assert "The paper claims" not in md and (tmp_path / "figures" / "theory_sweep.png").is_file()
    theory = json.loads((tmp_path / "theory.json").read_text())["sweep"]
    assert theory["setting"] == "look_cost" and [p["label"] for p in theory["groups"][0]["points"]] == [
        "look0.5", "look1.0", "look2.0"]


def test_the_header_reads_the_stored_protocols_fields(tmp_path):
    p = make_protocol(tasks=["simple_stack"], robots=["panda"], trials=2, num_objects=[3, 4], seed_base=7,
                      sensor_levels={"clean": {"sensor": "ideal"}, "small": {"sensor": "noisy", "camera_size": 112}})
    evaluate(p, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False)
    md = (tmp_path / "report.md").read_text()
    assert ("Tasks simple_stack; robots panda; policies nesy, symbolic-threshold; 2 trials per cell on seeds 7..8"
            in md)
    assert "sensor levels clean (ideal), small (noisy at 112 px); object set primitive; num_objects [3, 4];" in md
    assert "8 of 8 episodes stored" in md


def test_paper_table_lists_only_published_numbers():
    header, body = tables.paper_table([])
    assert header == ["task", "policy", "paper"]
    assert {(r[0], r[1]) for r in body} == {(t, p) for p, per in PAPER_SUCCESS.items() for t in per}
    assert ["simple_stack", "nesy", "94 %"] in body and ["clear_stack", "pomcp", "74 %"] in body


def test_paper_table_says_which_rows_are_not_built_and_which_not_run():
    """The Complex Stack table's nine rows: ours beside the paper's, NS-CL not built here."""
    cell = tables.CellSummary("complex_stack", "panda", "nesy", 50, 0.9, (0.79, 0.96), 4.0, 1.0, 0.1, 2.0, 5.0, 0)
    _, body = tables.paper_table([cell])
    complex_rows = {r[1]: r for r in body if r[0] == "complex_stack"}
    assert set(complex_rows) == {"nesy", "nesy-noinfo", "oracle", "symbolic-threshold", "ltn", "predinet",
                                 "ns-cl", "ns-vqa", "end-to-end"}
    assert complex_rows["nesy"] == ["complex_stack", "nesy", "88 %", "90 % [79, 96] (n=50)"]
    assert complex_rows["ns-cl"][-1] == "not built" and complex_rows["ltn"][-1] == "not run"


def test_failure_kinds_group_reasons_with_the_envs_verdict(run_dir):
    from nesy_maniskill.eval.episode import Verdict
    from nesy_maniskill.eval.tables import failure_kind

    with ResultStore(run_dir / DB_NAME) as store:
        row = store.rows()[0]

    def kind(failure, verdict):
        return failure_kind(dataclasses.replace(row, failure=failure, verdict=verdict))

    assert kind("budget", Verdict(1, 2, True, True, False, False)) == "budget (goal false)"
    assert kind("policy_stopped: goal holds", Verdict(2, 2, False, True, True, False)) == "policy_stopped (not static)"
    assert kind("budget", Verdict(2, 2, True, False, None, False)) == "budget (holding)"
    assert kind("error: ValueError: bad", None) == "error"
    assert kind(None, None) == ""


def test_report_reads_the_verdict_columns(run_dir):
    md = (run_dir / "report.md").read_text()
    # expected_verdict: nesy fails with the tower not at rest, the threshold policy with the goal false
    assert "| simple_stack | panda | nesy | budget (not static) | 1 |" in md
    assert "| simple_stack | panda | symbolic-threshold | budget (goal false) | 1 |" in md
    assert "| task | robot | policy | scored | success once | success at end | goal atoms at end |" in md
    # nesy: seed 0 succeeds, seed 1 crashed (no verdict), seed 2 fails after the goal held once
    assert "| simple_stack | panda | nesy | 2 | 100 % | 50 % | 100 % |" in md
    # threshold: seed 0 fails (1 of 2 goal atoms), seeds 1 and 2 succeed
    assert "| simple_stack | panda | symbolic-threshold | 3 | 67 % | 67 % | 83 % |" in md


def test_reliability_figure_of_a_small_run_says_too_few_beliefs(tmp_path, monkeypatch):
    """Below MIN_RELIABILITY_BELIEFS pairs the figure is a note, not zig-zag curves."""
    from nesy_maniskill.eval import figures
    from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, SymbolicState

    truth = SymbolicState.from_atoms(("a", "b", "c"), [])
    pair = (ProbabilisticSymbolicState.from_state(truth, p_true=0.8, p_false=0.3), truth)
    drawn: list[str] = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.append(
        " ".join(t.get_text() for ax in fig.axes for t in ax.texts) + "|" + fig.axes[0].get_title()) or path)
    figures.reliability_diagram([pair] * (figures.MIN_RELIABILITY_BELIEFS - 1), tmp_path / "r.png")
    figures.reliability_diagram([pair] * figures.MIN_RELIABILITY_BELIEFS, tmp_path / "r.png")
    assert drawn[0].startswith(f"too few beliefs for a reliability diagram:\n{figures.MIN_RELIABILITY_BELIEFS - 1}")
    assert drawn[1] == f"|reliability over {figures.MIN_RELIABILITY_BELIEFS} beliefs"


def test_sweep_figure_series_hold_only_entries_identical_apart_from_the_swept_setting(run_dir):
    """A tuning protocol's memory-less and fewer-retries entries at one tau are not points of
    the tau sweep, and the two-entry belief_memory contrast loses to the sweep with more points."""
    with ResultStore(run_dir / DB_NAME) as store:
        row = store.rows()[0]
    policies = [{"name": "nesy", "label": "paper", "settings": {"tau_plan": 0.73, "belief_memory": 0.0}},
                *({"name": "nesy", "label": f"mem{t}", "settings": {"tau_plan": t, "belief_memory": 0.5}} for t in (0.6, 0.73, 0.9)),
                {"name": "nesy", "label": "r1", "settings": {"tau_plan": 0.73, "belief_memory": 0.5, "max_retries": 1}}]
    rows = [dataclasses.replace(row, policy=e["label"], success=k % 2 == 0) for k, e in enumerate(policies)]
    setting, series = report_mod._sweeps(rows, stored_protocol(policies))
    assert setting == "tau_plan"
    assert list(series) == [f"nesy (belief_memory=0.5, max_retries unset) {row.task}/{row.robot}"]
    assert [p[:2] for p in series[next(iter(series))]] == [(0.6, 0.0), (0.73, 1.0), (0.9, 0.0)]
