"""Tables, comparisons and figures from a results store (``nesy-maniskill report RUN_DIR``).

Everything is rebuilt from ``RUN_DIR/results.sqlite`` alone (the protocol is stored in
it too), so a report can be regenerated at any time, also while a run is still going.
Outputs, all in ``RUN_DIR``: ``report.md``, ``report.html`` (self-contained, figures
referenced relatively), ``summary.json`` and ``figures/*.png``.

Conventions, stated once:

* a crashed episode (error row) counts as a trial and a failure, and is counted in
  ``errors``; actions and the information-gathering ratio are over episodes that ran;
* the information-gathering ratio is pooled: all information actions / all actions;
* planning time is per decision, pooled over the cell's episodes;
* comparisons pair the reference policy (``nesy``) with each other policy on the seeds
  both ran in the same task x robot cell; ``diff`` is reference minus baseline;
* the value of information (:mod:`~nesy_maniskill.eval.voi`, ``value_of_information`` in
  summary.json) is observational; success against measured F1
  (:mod:`~nesy_maniskill.eval.degradation`, ``degradation``) is there only for a protocol
  with ``sensor_levels``.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from nesy_maniskill.eval import degradation, theory, voi
from nesy_maniskill.eval.document import Document
from nesy_maniskill.eval.paper import PAPER_SOURCE
from nesy_maniskill.eval.pool import episode_stem
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.provenance import COMMIT_KEY, mixed_commits_warning
from nesy_maniskill.eval.records import belief_pairs, load_frame
from nesy_maniskill.eval.stats import holm, wilson
from nesy_maniskill.eval.store import EpisodeRow, load_run
from nesy_maniskill.eval.sweeps import sweep_axis
from nesy_maniskill.eval.tables import (
    REFERENCE,
    CellSummary,
    ComparisonRow,
    cell_table,
    compare,
    compare_pooled,
    comparison_table,
    failure_kind,
    paper_table,
    pooled_table,
    summarize,
    verdict_table,
)
from nesy_maniskill.tasks.config import DEFAULT_CAMERA_SIZE

CALIBRATION_FILE = "calibration.json"
"""Optional file in a run folder: a list of ``{"belief", "truth"}`` records (see records.py)."""


def _versions(rows: Sequence[EpisodeRow]) -> dict[str, Any]:
    """Each package's version, or the sorted list of versions when rows disagree."""
    seen: dict[str, set[str]] = {}
    for r in rows:
        for k, v in r.versions.items():
            seen.setdefault(k, set()).add(v)
    return {k: next(iter(v)) if len(v) == 1 else sorted(v) for k, v in seen.items()}


def _clean(value: Any) -> Any:
    """JSON-safe: NaN/inf -> None, tuples -> lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def _sensing(protocol: Protocol) -> str:
    """The sensor a run's envs used, or its sensor levels (each a task suffix ``@level``)."""
    def one(sensor: str, dr: bool, size: int) -> str:
        return f"{sensor}{' with domain randomization' if dr else ''}{f' at {size} px' if size != DEFAULT_CAMERA_SIZE else ''}"

    if protocol.sensor_levels:
        return "sensor levels " + ", ".join(
            f"{lv.name} ({one(lv.sensor, lv.domain_randomization, lv.camera_size)})" for lv in protocol.sensor_levels)
    return "sensor " + one(protocol.sensor, protocol.domain_randomization, protocol.camera_size)


def _perception_kind(protocol: Protocol) -> str:
    """How honest the run's perception is, printed beside its numbers: privileged
    translators read the simulator's segmentation or state, sensor-only ones do not."""
    from nesy_maniskill.perception.registry import translator_privileged

    try:
        privileged = translator_privileged(protocol.translator.name)
    except ValueError:
        return "not installed here: privileged unknown"
    return "privileged: reads the simulator" if privileged else "sensor-only, not privileged"


def _own_translators(protocol: Protocol) -> str:
    """The policies that perceive with a translator of their own (the baselines'
    ``Policy.translator``), with its kind, as a clause for the report's header."""
    from nesy_maniskill.perception.registry import translator_privileged
    from nesy_maniskill.policies import policy_class

    parts = []
    for entry in protocol.policies:
        try:
            own = policy_class(entry.name).translator
        except ValueError:  # a plug-in not installed here
            continue
        if own is not None:
            kind = "privileged" if translator_privileged(own) else "sensor-only"
            parts.append(f"{entry.label} on {own} ({kind})")
    return f"; own translators: {', '.join(parts)}" if parts else ""


def _header(protocol: Protocol) -> list[str]:
    """The report's opening paragraphs: what the run compared, on what, with which sensing."""
    def shown(num: int | tuple[int, int] | None) -> str:
        return str(list(num) if isinstance(num, tuple) else num)

    p = protocol
    built = p.realised_object_set if p.realised_object_set not in (None, p.object_set) else None
    out = [
        f"Tasks {', '.join(p.tasks)}; robots {', '.join(p.robots)}; policies "
        f"{', '.join(p.labels())}; {p.trials} trials per cell on "
        f"seeds {p.seed_base}..{p.seed_base + p.trials - 1} (common to all "
        f"policies); translator {p.translator.name} ({_perception_kind(p)})"
        f"{_own_translators(p)}; "
        f"{_sensing(p)}; "
        f"object set {p.object_set}"
        f"{' (built: ' + built + ')' if built else ''}; "
        f"num_objects {shown(p.num_objects) if p.num_objects else 'task default'}; goal "
        f"{p.goal_template or 'task default'}; at most {p.max_actions} actions."
    ]
    for v in p.variants:
        out.append(
            f"Task {v.name} is {v.env} with num_objects {shown(v.num_objects) if v.num_objects else 'its default'} "
            f"and goal {v.goal_template or 'its default'}."
        )
    return out


def summary_json(
    cells: Sequence[CellSummary], comparisons: Sequence[ComparisonRow],
    protocol: Protocol | None, versions: Mapping[str, Any],
    pooled: Sequence[ComparisonRow] = (),
) -> dict[str, Any]:
    comp = [{k: v for k, v in asdict(c).items() if k != "pairs"} for c in comparisons]
    adjusted = holm([c.p_mcnemar for c in pooled])
    return _clean({
        "rows": [asdict(c) for c in cells],
        "comparisons": comp,
        "pooled_comparisons": [{**asdict(c), "p_holm": p} for c, p in zip(pooled, adjusted, strict=True)],
        "protocol": protocol.to_dict() if protocol else {},
        "perception": _perception_kind(protocol) if protocol else None,
        "versions": dict(versions),
    })


# ---------------------------------------------------------------------- figures
def _sweeps(
    rows: Sequence[EpisodeRow], protocol: Protocol | None
) -> tuple[str, dict[str, list[tuple[float, float, float, float]]]] | None:
    """Success against the run's sweep axis (:func:`~nesy_maniskill.eval.sweeps.sweep_axis`:
    a policy listed several times, distinct labels, at different values of one numeric
    setting, its other settings identical), one series per sweep group and cell; None when
    the protocol has no such sweep or its entries no rows."""
    axis = sweep_axis(protocol, min_values=2)
    if axis is None:
        return None
    setting, groups = axis
    series: dict[str, list[tuple[float, float, float, float]]] = {}
    for group in groups:
        for label, value in group.values.items():
            for (task, robot), cell in _group_rows(r for r in rows if r.policy == label).items():
                wins = sum(r.success for r in cell)
                lo, hi = wilson(wins, len(cell))
                series.setdefault(f"{group.name} {task}/{robot}", []).append((value, wins / len(cell), lo, hi))
    return (setting, series) if series else None


def _group_rows(rows: Iterable[EpisodeRow]) -> dict[tuple[str, str], list[EpisodeRow]]:
    out: dict[tuple[str, str], list[EpisodeRow]] = {}
    for r in rows:
        out.setdefault((r.task, r.robot), []).append(r)
    return out


def _calibration_records(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / CALIBRATION_FILE
    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    if not isinstance(data, list):
        raise ValueError(f"{path} must hold a list of {{'belief', 'truth'}} records, got {type(data).__name__}")
    return [{"info": rec} for rec in data]


def frame_file(run_dir: Path, row: EpisodeRow) -> Path:
    """Where a run keeps an episode's first camera frame (see ``RunContext.frame_path``)."""
    return run_dir / "frames" / f"{episode_stem(row.task, row.robot, row.policy, row.seed)}.npz"


def _figures(run_dir: Path, rows: Sequence[EpisodeRow], cells: Sequence[CellSummary],
             protocol: Protocol | None, reference: str, doc: Document) -> list[str]:
    """Draw every figure the data allow into ``run_dir/figures``; say what the others need."""
    from nesy_maniskill.eval import figures

    fig_dir = run_dir / "figures"
    made = []
    cell_dicts = [
        {**asdict(c), "ci_lo": c.ci95[0], "ci_hi": c.ci95[1],
         "act_lo": c.mean_actions - c.sd_actions, "act_hi": c.mean_actions + c.sd_actions}
        for c in cells
    ]

    def add(name: str, caption: str) -> None:
        made.append(name)
        doc.image(f"figures/{name}", caption)

    figures.grouped_bars(cell_dicts, "success_rate", "ci_lo", "ci_hi", "success rate", fig_dir / "success.png", (0, 1.05))
    add("success.png", "Success rate per task, robot and policy, with Wilson 95 % intervals.")
    figures.grouped_bars(cell_dicts, "mean_actions", "act_lo", "act_hi", "actions per episode", fig_dir / "actions.png")
    add("actions.png", "Actions per episode (mean ± sd; information actions included).")
    samples: dict[tuple[str, str], list[float]] = {}
    for r in rows:
        samples.setdefault((r.task, r.policy), []).extend(r.plan_ms)
    samples = {k: v for k, v in samples.items() if v}
    if samples:
        figures.planning_times(samples, fig_dir / "planning.png")
        add("planning.png", "Planning time per decision (log scale; robots pooled).")

    ordered = sorted(rows, key=lambda r: (r.policy != reference, not r.success))
    pairs = [p for r in ordered for p in belief_pairs(r.decisions)]
    source = "the decisions' stored beliefs"
    if not pairs:
        pairs = belief_pairs(_calibration_records(run_dir))
        source = CALIBRATION_FILE
    if pairs:
        figures.reliability_diagram(pairs, fig_dir / "reliability.png")
        add("reliability.png", f"Reliability diagram per relation, from {source}.")
        belief, truth = pairs[0]
        figures.confidence_heatmaps(belief, truth, fig_dir / "heatmaps.png", f"one scene's belief ({source})")
        add("heatmaps.png", "Per-relation confidence heatmaps of one scene's belief (rows: first argument).")
    else:
        doc.para(
            "Reliability diagram and confidence heatmaps: not drawn. They need beliefs paired with the "
            "simulator's true state, which this run's decision records do not hold (a runner that puts "
            "info['belief'] and info['truth'] into its DecisionRecords provides them; see "
            f"nesy_maniskill/eval/records.py), or a {CALIBRATION_FILE} in the run folder."
        )
    found = _sweeps(rows, protocol)
    if found:
        setting, series = found
        figures.sweep(series, setting, fig_dir / "sweep.png")
        add("sweep.png", f"Success rate against {setting} (Wilson 95 % intervals).")
    else:
        doc.para(
            "Threshold sweep: not drawn. It needs a protocol that lists one policy several times "
            "(distinct labels) with different values of one numeric setting, e.g. tau_plan."
        )
    with_frame = [(r, f) for r in ordered if (f := frame_file(run_dir, r)).is_file() and belief_pairs(r.decisions)]
    if with_frame:
        # prefer an episode of the reference policy that gathered information
        r, f = min(with_frame, key=lambda rf: (rf[0].policy != reference, rf[0].info_actions == 0, not rf[0].success))
        belief, truth = belief_pairs(r.decisions)[0]
        title = f"{r.task} / {r.robot} / {r.policy} / seed {r.seed}: " + ("success" if r.success else str(r.failure))
        figures.pipeline(load_frame(f), belief, truth, r.decisions, title, fig_dir / "pipeline.png")
        add("pipeline.png", "One episode through the pipeline: camera images, detected objects, the first "
            "belief's On and Clear confidences, the plan and the actions taken ([info]: information actions).")
    else:
        doc.para("Pipeline figure: not drawn. It needs the first camera frame of an episode, which runs "
                 "keep for trial 0 of every cell and policy under frames/.")
    shown = next((r for r in ordered if r.decisions), None)
    if shown is not None:
        title = f"{shown.task} / {shown.robot} / {shown.policy} / seed {shown.seed}: " + (
            "success" if shown.success else str(shown.failure))
        figures.episode_timeline(shown.decisions, title, fig_dir / "timeline.png")
        add("timeline.png", "One episode's decisions: belief uncertainty U and planning time per step "
            "(green: action succeeded, red: failed, grey: stop).")
    return made


def _failures(doc: Document, rows: Sequence[EpisodeRow], protocol: Protocol | None) -> None:
    """The report's section on why episodes failed: reasons with the verdict's first failed
    condition, the verdicts per cell, and the crashed episodes."""
    doc.heading(2, "Failure reasons")
    reasons = Counter((r.task, r.robot, r.policy, failure_kind(r)) for r in rows if not r.success)
    if reasons:
        doc.table(["task", "robot", "policy", "reason", "episodes"],
                  [[*k, str(n)] for k, n in sorted(reasons.items())])
    else:
        doc.para("Every stored episode succeeded.")
    header, body = verdict_table(rows, protocol)
    if body:
        doc.para("The env's verdicts (from the simulator, never shown to the policies): success once: "
                 "the goal held, objects at rest and the hand empty, at some decision; at end: after "
                 "the final settling.")
        doc.table(header, body)
        unscored = sum(r.verdict is None and r.error is None for r in rows)
        if unscored:
            doc.para(f"{unscored} episodes that ran have no verdict: the successful episodes of a run "
                     "stored before verdicts had their own columns (its failures kept theirs).")
    crashed = [r for r in rows if r.error is not None]
    if crashed:
        doc.para("Crashed episodes (full tracebacks are in results.sqlite, column 'error'):")
        doc.table(["task", "robot", "policy", "seed", "error"],
                  [[r.task, r.robot, r.policy, str(r.seed), str(r.failure)] for r in crashed])


# ---------------------------------------------------------------------- report
@dataclass(frozen=True)
class Report:
    cells: list[CellSummary]
    comparisons: list[ComparisonRow]
    summary: dict[str, Any]  # the content of summary.json
    figures: list[str]  # file names under figures/


def build_report(run_dir: str | Path, reference: str = REFERENCE) -> Report:
    """Write report.md, report.html, summary.json, theory.json and figures/ into ``run_dir``."""
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    rows, protocol = run.rows, run.protocol
    cells = summarize(rows, protocol)
    comparisons = compare(rows, protocol, reference)
    pooled = compare_pooled(rows, protocol, reference)
    versions = _versions(rows)
    summary = summary_json(cells, comparisons, protocol, versions, pooled)
    mixed = mixed_commits_warning(r.versions.get(COMMIT_KEY, "") for r in rows)
    if mixed:
        summary["warnings"] = [mixed]

    name = protocol.name if protocol else run_dir.name
    doc = Document()
    doc.heading(1, f"Evaluation report: {name}")
    for line in _header(protocol) if protocol else ():
        doc.para(line)
    expected = len(protocol.jobs()) if protocol else len(rows)
    errors = sum(r.error is not None for r in rows)
    doc.para(f"{len(rows)} of {expected} episodes stored; {errors} crashed (counted as failures)."
             + (f" {run.others} stored episodes are of other settings and not counted." if run.others else ""))
    doc.para("Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()) + ".")
    if mixed:
        doc.para(f"**{mixed}**")

    doc.heading(2, "Results")
    doc.table(*cell_table(cells))
    doc.para("Info ratio: information-gathering actions / all actions (pooled). Planning time: per "
             "decision, pooled over the cell's episodes.")

    doc.heading(2, f"Paired comparisons: {reference} against each baseline")
    if comparisons:
        doc.table(*comparison_table(comparisons))
        doc.para(
            "Pairs: seeds both policies ran. diff: success-rate difference (reference - baseline) with "
            "Newcombe's paired 95 % interval. McNemar: exact binomial test on discordant pairs. Paired t "
            "and Cohen's d_z (mean / sd of the per-seed differences) are on the success indicators; "
            "Cohen's h = 2 asin sqrt(p1) - 2 asin sqrt(p2)."
        )
    else:
        doc.para(f"No comparisons: the run holds no episodes of {reference!r} paired with another policy.")
    if pooled:
        doc.heading(2, f"Paired comparisons pooled over the cells: {reference} against each baseline")
        doc.table(*pooled_table(pooled))
        doc.para("Pairs: the (task, robot, seed) triples both policies ran. p Holm: McNemar's p adjusted "
                 "with Holm's step-down method over this table's comparisons.")

    doc.heading(2, "Against the paper")
    header, body = paper_table(cells)
    ran = {c.task for c in cells}
    body = [row for row in body if row[0] in ran]
    if body:
        doc.table(header, body)
        doc.para(f"Paper numbers: {PAPER_SOURCE}.")
    else:
        doc.para(f"Nothing to compare: {PAPER_SOURCE} has none of this run's tasks ({', '.join(sorted(ran))}).")

    _failures(doc, rows, protocol)
    summary["value_of_information"] = _clean(voi.section(doc, rows, protocol.labels() if protocol else []))
    degraded, made = degradation.section(doc, rows, protocol, run_dir / "figures", reference)
    if degraded is not None:
        summary["degradation"] = _clean(degraded)

    doc.heading(2, "Figures")
    made += _figures(run_dir, rows, cells, protocol, reference, doc) if rows else []
    if not rows:
        doc.para("No episodes stored yet.")

    doc.heading(2, "Theory experiments")
    measured = theory.measure(rows, protocol)
    for line in theory.findings(measured):
        doc.para(line)
    for name, caption in theory.figures(measured, run_dir / "figures"):
        made.append(name)
        doc.image(f"figures/{name}", caption)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (run_dir / "theory.json").write_text(json.dumps(theory.stored(measured), indent=2))
    (run_dir / "report.md").write_text(doc.markdown())
    (run_dir / "report.html").write_text(doc.html(f"Evaluation report: {name}"))
    return Report(cells, comparisons, summary, made)
