"""Success against perception quality, for a protocol with ``sensor_levels`` (issue 19).

A protocol with sensor levels stores every task as ``<task>@<level>``
(:func:`~nesy_maniskill.eval.protocol_parts.level_task`). Each level's perception
quality is measured **in the run**, not taken from a benchmark: the micro F1 (threshold
0.5, every atom of the five relations, i.e. the off-diagonal entries of the binary ones
and all of ``Clear``, as :func:`~nesy_maniskill.symbolic.labels.paired_arrays` counts
them) of the (belief, true state) pair the runner stores in each episode's first
decision, pooled over all of the level's episodes of the policies that perceive with the
protocol's translator and its MRF. Policies with a translator of their own
(``Policy.translator``), oracle perception (``needs_oracle_perception``) or no MRF
refinement (``refine_with_mrf``) saw other beliefs and are left out of the F1, not of
the success table.

Success is then drawn against that F1, one line per policy label: pooled over the
run's tasks and robots, and one panel per (base task, robot). Where the lines part is read
off paired tests, one per level and baseline: the reference policy against each other one
on the level's (task, robot, seed) triples, with Holm's correction over all of them, since
a cell of 30 seeds alone cannot show the few points information gathering buys.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.protocol_parts import split_task
from nesy_maniskill.eval.records import belief_pairs
from nesy_maniskill.eval.stats import holm, wilson
from nesy_maniskill.eval.store import EpisodeRow
from nesy_maniskill.eval.tables import REFERENCE, ComparisonRow, compare_pooled, pooled_table
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.thresholds import precision_recall_f1

THRESHOLD = 0.5
POOLED = "all"
FIGURE = "degradation.png"
ADVANTAGE_FIGURE = "degradation_advantage.png"


def protocol_perceivers(protocol: Protocol) -> tuple[list[str], dict[str, str]]:
    """(labels that perceive with the protocol's translator and MRF, {other label: why not})."""
    from nesy_maniskill.policies import policy_class

    mine, others = [], {}
    for entry in protocol.policies:
        try:
            cls = policy_class(entry.name)
        except ValueError:
            others[entry.label] = "not installed here"
            continue
        if cls.needs_oracle_perception:
            others[entry.label] = "oracle perception"
        elif cls.translator is not None:
            others[entry.label] = f"own translator {cls.translator}"
        elif not cls.refine_with_mrf:
            others[entry.label] = "no MRF refinement"
        else:
            mine.append(entry.label)
    return mine, others


@dataclass(frozen=True)
class LevelQuality:
    level: str
    sensor: str
    domain_randomization: bool
    camera_size: int
    beliefs: int  # first-decision beliefs the F1 is measured on
    atoms: int
    precision: float
    recall: float
    f1: float  # NaN without beliefs


def measure_f1(pairs: Sequence[tuple[Any, Any]], threshold: float = THRESHOLD) -> tuple[float, float, float, int]:
    """(precision, recall, micro F1, atoms) of ``p > threshold`` over all atoms of the pairs."""
    if not pairs:
        return math.nan, math.nan, math.nan, 0
    data = paired_arrays([b for b, _ in pairs], [t for _, t in pairs])
    pred = np.concatenate([p > threshold for p, _ in data.values()])
    lab = np.concatenate([y for _, y in data.values()])
    prec, rec, f1 = precision_recall_f1(pred, lab)
    return float(prec), float(rec), float(f1), int(lab.size)


def level_quality(rows: Sequence[EpisodeRow], protocol: Protocol) -> list[LevelQuality]:
    """Each sensor level's settings and F1 measured on its episodes' first beliefs."""
    perceivers = set(protocol_perceivers(protocol)[0])
    out = []
    for lv in protocol.sensor_levels:
        pairs = [p for r in rows if split_task(r.task)[1] == lv.name and r.policy in perceivers
                 for p in belief_pairs(r.decisions[:1])]
        prec, rec, f1, atoms = measure_f1(pairs)
        out.append(LevelQuality(lv.name, lv.sensor, lv.domain_randomization, lv.camera_size,
                                len(pairs), atoms, prec, rec, f1))
    return out


@dataclass(frozen=True)
class LevelSuccess:
    level: str
    task: str  # base task, or POOLED
    robot: str  # or POOLED
    policy: str
    episodes: int  # crashed ones included, as failures (the report's convention)
    successes: int
    ci95: tuple[float, float]

    @property
    def rate(self) -> float:
        return self.successes / self.episodes if self.episodes else math.nan


def level_success(rows: Sequence[EpisodeRow], protocol: Protocol) -> list[LevelSuccess]:
    """Success per level x (base task, robot) x label, and per level x label pooled."""
    levels = [lv.name for lv in protocol.sensor_levels]
    labels = list(dict.fromkeys([*protocol.labels(), *(r.policy for r in rows)]))
    cells = list(dict.fromkeys((split_task(r.task)[0], r.robot) for r in rows))
    out = []
    for level in levels:
        at = [r for r in rows if split_task(r.task)[1] == level]
        for label in labels:
            for task, robot in [(POOLED, POOLED), *cells]:
                sel = [r for r in at if r.policy == label and (task == POOLED or (split_task(r.task)[0], r.robot) == (task, robot))]
                if sel:
                    wins = sum(r.success for r in sel)
                    out.append(LevelSuccess(level, task, robot, label, len(sel), wins, wilson(wins, len(sel))))
    return out


def level_comparisons(rows: Sequence[EpisodeRow], protocol: Protocol,
                      reference: str = REFERENCE) -> list[ComparisonRow]:
    """Per level, ``reference`` against each other label paired on (task, robot, seed) over
    the level's cells; each row's ``task`` names its level and ``robot`` is POOLED."""
    out = []
    for level in protocol.sensor_levels:
        at = [r for r in rows if split_task(r.task)[1] == level.name]
        out += [replace(c, task=level.name) for c in compare_pooled(at, protocol, reference, min_cells=1)]
    return out


def comparison_table(comparisons: Sequence[ComparisonRow]) -> tuple[list[str], list[list[str]]]:
    """The pooled table (Holm over all rows) with its task column named level, less the robot one."""
    header, body = pooled_table(comparisons)
    at = header.index("robot")
    return (["level", *header[at + 1:]], [[row[0], *row[at + 1:]] for row in body])


def _comparison_entry(c: ComparisonRow, p_holm: float) -> dict[str, Any]:
    """A per-level comparison for summary.json: its task as ``level``, no robot (always POOLED)."""
    entry = asdict(c)
    entry["level"] = entry.pop("task")
    del entry["robot"]
    return {**entry, "p_holm": p_holm}


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.0f} %"


def _cell(s: LevelSuccess | None) -> str:
    if s is None:
        return "-"
    lo, hi = s.ci95
    return f"{_pct(s.rate)} [{100 * lo:.0f}, {100 * hi:.0f}] (n={s.episodes})"


def tables(quality: Sequence[LevelQuality], success: Sequence[LevelSuccess]) -> list[tuple[list[str], list[list[str]]]]:
    """The level table (settings, F1, pooled success per label), then success per cell."""
    labels = list(dict.fromkeys(s.policy for s in success))
    index = {(s.level, s.task, s.robot, s.policy): s for s in success}
    head = ["level", "sensor", "domain randomization", "camera px", "F1 (P / R)", "beliefs", *labels]
    body = [[q.level, q.sensor, "on" if q.domain_randomization else "off", str(q.camera_size),
             f"{q.f1:.3f} ({q.precision:.2f} / {q.recall:.2f})" if math.isfinite(q.f1) else "no beliefs",
             str(q.beliefs), *(_cell(index.get((q.level, POOLED, POOLED, lbl))) for lbl in labels)]
            for q in quality]
    cells = list(dict.fromkeys((s.task, s.robot) for s in success if s.task != POOLED))
    per_cell = [[q.level, task, robot, *(_cell(index.get((q.level, task, robot, lbl))) for lbl in labels)]
                for task, robot in cells for q in quality]
    return [(head, body), (["level", "task", "robot", *labels], per_cell)]


def figure_panels(quality: Sequence[LevelQuality], success: Sequence[LevelSuccess]) -> dict[str, dict[str, list[tuple[float, float, float, float]]]]:
    """{panel title: {label: [(F1, rate, CI low, CI high), ...]}} for levels with a measured F1."""
    f1 = {q.level: q.f1 for q in quality if math.isfinite(q.f1)}
    panels: dict[str, dict[str, list[tuple[float, float, float, float]]]] = {}
    for s in success:
        if s.level in f1:
            title = "all tasks and robots" if s.task == POOLED else f"{s.task} / {s.robot}"
            panels.setdefault(title, {}).setdefault(s.policy, []).append((f1[s.level], s.rate, *s.ci95))
    return panels


def advantage_lines(quality: Sequence[LevelQuality],
                    compared: Sequence[ComparisonRow]) -> dict[str, list[tuple[float, float, float, float]]]:
    """{baseline: [(F1, diff, CI low, CI high), ...]} for levels with a measured F1."""
    f1 = {q.level: q.f1 for q in quality if math.isfinite(q.f1)}
    lines: dict[str, list[tuple[float, float, float, float]]] = {}
    for c in compared:
        if c.task in f1 and math.isfinite(c.diff):
            lines.setdefault(c.baseline, []).append((f1[c.task], c.diff, *c.ci95))
    return lines


def section(doc: Any, rows: Sequence[EpisodeRow], protocol: Protocol | None, fig_dir: Path,
            reference: str = REFERENCE) -> tuple[dict[str, Any] | None, list[str]]:
    """Write the report's section (only for a protocol with sensor levels) into ``doc``;
    return (the summary.json entry or None, the figures drawn)."""
    if protocol is None or not protocol.sensor_levels:
        return None, []
    from nesy_maniskill.eval import figures

    quality = level_quality(rows, protocol)
    success = level_success(rows, protocol)
    perceivers, others = protocol_perceivers(protocol)
    doc.heading(2, "Success against measured perception quality")
    doc.para(
        "Each level's F1 is measured in this run: micro F1 at threshold 0.5 over every atom of the five "
        "relations in the first belief of each episode of the level (the belief beside the simulator's true "
        f"state the runner stores), pooled over the policies perceiving with the protocol's translator "
        f"{protocol.translator.name} and its MRF ({', '.join(perceivers) or 'none'})"
        + (f"; left out of the F1: {', '.join(f'{k} ({v})' for k, v in others.items())}" if others else "")
        + ". Success: Wilson 95 % intervals; crashed episodes count as failures.")
    made = []
    for header, body in tables(quality, success):
        if body:
            doc.table(header, body)
    panels = figure_panels(quality, success)
    if panels:
        figures.degradation(panels, fig_dir / FIGURE)
        made.append(FIGURE)
        doc.image(f"figures/{FIGURE}", "Success rate against the F1 measured at each sensor level, one line per "
                  "policy (Wilson 95 % intervals): pooled, then per task and robot.")
    else:
        doc.para("Success against F1: not drawn; no level has first-decision beliefs to measure its F1 on.")
    compared = level_comparisons(rows, protocol, reference)
    if compared:
        doc.heading(3, f"Paired comparisons per level: {reference} against each baseline")
        doc.table(*comparison_table(compared))
        doc.para("Pairs: the level's (task, robot, seed) triples both policies ran. p Holm: McNemar's p "
                 "adjusted with Holm's step-down method over every level and baseline of this table.")
        lines = advantage_lines(quality, compared)
        if lines:
            figures.advantage(lines, reference, fig_dir / ADVANTAGE_FIGURE)
            made.append(ADVANTAGE_FIGURE)
            doc.image(f"figures/{ADVANTAGE_FIGURE}", f"{reference}'s paired success difference against each "
                      "baseline (Newcombe 95 % intervals), all tasks and robots, against the F1 measured at each "
                      "level (lines dodged sideways): above zero, the reference succeeds more often at that level.")
    entry = {"threshold": THRESHOLD, "f1_from": perceivers, "f1_excluded": others,
             "levels": [asdict(q) for q in quality],
             "success": [{**asdict(s), "rate": s.rate} for s in success],
             "comparisons": [_comparison_entry(c, p)
                             for c, p in zip(compared, holm([c.p_mcnemar for c in compared]), strict=True)]}
    return entry, made
