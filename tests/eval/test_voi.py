"""Value of information from stored decisions, on hand-made episodes with hand-counted answers."""

import math

import episode_fns
import pytest
from episode_fns import make_protocol

from nesy_maniskill.eval import voi
from nesy_maniskill.eval.document import Document
from nesy_maniskill.eval.episode import Verdict
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.report import build_report
from nesy_maniskill.eval.stats import wilson
from nesy_maniskill.eval.store import EpisodeRow


def _row(decisions, success, policy="nesy", name="nesy", task="simple_stack", robot="panda", seed=0,
         error=None, once=True):
    verdict = None if error or once is None else Verdict(2, 2, True, True, once, success)
    return EpisodeRow(
        task=task, robot=robot, policy=policy, policy_name=name, trial=seed, seed=seed, success=success,
        actions=len(decisions), info_actions=0, plan_ms=[], perception_ms=[], wall_s=0.0, failure=None,
        error=error, versions={}, config_hash="h", decisions=decisions, spec={}, verdict=verdict,
    )


def _dec(action, plan=None, status="solved"):
    info = {} if plan is None else {"plan": plan, "plan_status": status}
    return {"action": action, "reason": "", "plan_ms": 1.0, "uncertainty": 0.2, "outcome": "ok", "info": info}


STOP = _dec(None, [])


def nesy_rows():
    return [
        # a look, then a different plan (and first action): changed
        _row([_dec("look_closer(o1)", ["pick(o1)", "place(o1, o2)"]), _dec("pick(o2)", ["pick(o2)", "place(o2, o1)"]),
              STOP], success=True, seed=0),
        # a look that left the plan as it was; the episode failed although the goal held once
        _row([_dec("look_closer(o1)", ["pick(o1)", "place(o1, o2)"]), _dec("pick(o1)", ["pick(o1)", "place(o1, o2)"])],
             success=False, seed=1, once=True),
        _row([_dec("pick(o1)", ["pick(o1)"]), STOP], success=True, seed=2),
        _row([_dec("pick(o1)", ["pick(o1)"]), STOP], success=True, seed=3),
        # crashed: no decisions, left out
        _row([], success=False, seed=4, error="Traceback"),
        # the look was the last decision: nothing to compare it with
        _row([_dec("pick(o1)", ["pick(o1)"]), _dec("push_obstacle(o2, o1)", ["place(o1, o2)"])], success=False, seed=5,
             once=False),
    ]


def test_counts_plan_changes_and_success_split_by_hand():
    row = voi.voi_row("nesy", voi.POOLED, voi.POOLED, nesy_rows())
    assert (row.episodes, row.with_info, row.info_actions) == (5, 3, 3)
    assert row.share == pytest.approx(0.6)
    assert row.plan_changes == voi.PlanChanges(compared=2, changed=1, first_action_changed=1)
    end = row.success_at_end
    assert (end.with_info.successes, end.with_info.n, end.without_info.successes, end.without_info.n) == (1, 3, 2, 2)
    assert end.with_info.ci95 == pytest.approx(wilson(1, 3))
    # Fisher on [[1, 2], [2, 0]]: P(a) = C(3,a) C(2,3-a) / C(5,3) = 0.3, 0.6, 0.1 for a = 1, 2, 3;
    # two-sided: the tables no likelier than the observed one (a = 1: 0.3, a = 3: 0.1)
    assert end.p_fisher == pytest.approx(0.4)
    once = row.success_once
    assert (once.with_info.successes, once.with_info.n, once.without_info.successes) == (2, 3, 2)
    assert once.p_fisher == pytest.approx(1.0)


def test_an_information_action_stored_as_the_plans_first_step_is_dropped_before_comparing():
    rows = [_row([_dec("look_closer(o1)", ["look_closer(o1)", "pick(o1)"]), _dec("pick(o1)", ["pick(o1)"])], True)]
    assert voi.plan_changes(rows) == voi.PlanChanges(1, 0, 0)
    # a status change alone (same empty plan) is a change, and the first action is unchanged
    rows = [_row([_dec("look_closer(o1)", [], status="unsolvable"), _dec("pick(o1)", [], status="solved")], True)]
    assert voi.plan_changes(rows) == voi.PlanChanges(1, 1, 0)


def test_policies_without_a_stored_plan_are_not_applicable_and_missing_verdicts_say_so():
    looks = [{"action": "look_closer(o1)", "outcome": "ok", "info": {"p_goal": 0.2, "sims": 900}},
             {"action": "pick(o1)", "outcome": "ok", "info": {"p_goal": 0.4}}]
    row = voi.voi_row("pomcp", voi.POOLED, voi.POOLED, [_row(looks, True, "pomcp", "pomcp", once=None),
                                                        _row(looks[1:], False, "pomcp", "pomcp", once=None)])
    assert row.plan_changes is None and row.success_once is None and row.with_info == 1
    _, body = voi.voi_table([row])
    assert body[0][6] == "n/a (stores no plan)" and body[0][-3:] == ["not stored"] * 3
    # one group empty: no test
    only = voi.voi_row("x", voi.POOLED, voi.POOLED, [_row(looks, True, "x", "pomcp")])
    assert math.isnan(only.success_at_end.p_fisher) and voi.voi_table([only])[1][0][9] == "-"


def test_rows_per_label_pooled_then_per_cell_and_the_report_section():
    rows = nesy_rows() + [_row([_dec("pick(o1)", ["pick(o1)"]), STOP], True, task="clear_stack", seed=7),
                          _row([_dec("pick(o1)", ["pick(o1)"])], False, policy="thr", name="symbolic-threshold")]
    found = voi.value_of_information(rows, ["thr", "nesy"])
    assert [(r.policy, r.task) for r in found] == [
        ("thr", "all"), ("thr", "simple_stack"), ("nesy", "all"), ("nesy", "simple_stack"), ("nesy", "clear_stack")]
    assert found[2].episodes == 6 and found[3].episodes == 5 and found[4].with_info == 0
    doc = Document()
    entry = voi.section(doc, rows, ["nesy", "thr"])
    md = doc.markdown()
    assert "## Value of information" in md and "Observational, not causal" in md
    assert "| nesy | all | all | 6 | 3 (50 %) | 3 | 1/2 (50 %); first action 1 |" in md
    assert "| thr | all | all | 1 | 0 (0 %) | 0 | - (none compared) |" in md
    # only the gathering policy gets per-cell rows
    assert "| nesy | clear_stack | panda |" in md and "| thr | simple_stack |" not in md
    assert entry["rows"][0]["plan_changes"] == {"compared": 2, "changed": 1, "first_action_changed": 1}
    assert entry["rows"][0]["success_at_end"]["with_info"] == {"successes": 1, "n": 3, "rate": pytest.approx(1 / 3),
                                                               "ci95": pytest.approx(list(wilson(1, 3)))}


def test_the_reports_section_lists_the_stored_protocols_labels_in_its_order(tmp_path):
    """The report hands the section the labels of the run's stored protocol (parsed, not a
    mapping): in the protocol's order, a label without rows left out."""
    protocol = make_protocol(tasks=["simple_stack"], robots=["panda"], trials=2, policies=["symbolic-threshold", "nesy"])
    evaluate(protocol, tmp_path, workers=0, episode_fn=episode_fns.scripted, progress=False, report=False)
    rows = build_report(tmp_path).summary["value_of_information"]["rows"]
    assert list(dict.fromkeys(r["policy"] for r in rows)) == ["symbolic-threshold", "nesy"]
