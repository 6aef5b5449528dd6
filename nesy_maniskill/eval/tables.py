"""The report's tables: per-cell summaries, paired comparisons, verdicts, failure reasons.

Each table is computed from stored :class:`~nesy_maniskill.eval.store.EpisodeRow` s alone
and returned as a header and rows of strings, so the report writes the same table to
Markdown, HTML and the terminal. Conventions are stated in :mod:`nesy_maniskill.eval.report`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from nesy_maniskill.eval.paper import PAPER_SUCCESS
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.stats import compare_success, holm, mean_sd, percentile, wilson
from nesy_maniskill.eval.store import EpisodeRow

REFERENCE = "nesy"
POOLED = "all"  # the task and robot of a comparison pooled over the run's cells


# ---------------------------------------------------------------------- tables
@dataclass(frozen=True)
class CellSummary:
    task: str
    robot: str
    policy: str
    trials: int
    success_rate: float
    ci95: tuple[float, float]
    mean_actions: float
    sd_actions: float
    info_ratio: float
    plan_ms_median: float
    plan_ms_p95: float
    errors: int


@dataclass(frozen=True)
class ComparisonRow:
    task: str
    robot: str
    policy: str
    baseline: str
    pairs: int
    diff: float
    ci95: tuple[float, float]
    p_mcnemar: float
    p_ttest: float
    cohens_h: float
    cohens_d: float


def _order(rows: Sequence[EpisodeRow], protocol: Protocol | None) -> tuple[list, list, list]:
    """Tasks, robots and policy labels in protocol order, then any others the rows hold."""
    tasks = list(dict.fromkeys([*(protocol.task_names() if protocol else ()), *(r.task for r in rows)]))
    robots = list(dict.fromkeys([*(protocol.robots if protocol else ()), *(r.robot for r in rows)]))
    labels = list(dict.fromkeys([*(protocol.labels() if protocol else ()), *(r.policy for r in rows)]))
    return tasks, robots, labels


def _cells(rows: Sequence[EpisodeRow], protocol: Protocol | None) -> Iterable[tuple[str, str, str, list[EpisodeRow]]]:
    tasks, robots, labels = _order(rows, protocol)
    for task in tasks:
        for robot in robots:
            for label in labels:
                cell = [r for r in rows if (r.task, r.robot, r.policy) == (task, robot, label)]
                if cell:
                    yield task, robot, label, cell


def summarize(rows: Sequence[EpisodeRow], protocol: Protocol | None = None) -> list[CellSummary]:
    out = []
    for task, robot, label, cell in _cells(rows, protocol):
        ran = [r for r in cell if r.error is None]
        wins = sum(r.success for r in cell)
        actions = sum(r.actions for r in ran)
        plan = [v for r in ran for v in r.plan_ms]
        mean_a, sd_a = mean_sd([r.actions for r in ran])
        out.append(CellSummary(
            task=task, robot=robot, policy=label, trials=len(cell), success_rate=wins / len(cell),
            ci95=wilson(wins, len(cell)), mean_actions=mean_a, sd_actions=sd_a,
            info_ratio=sum(r.info_actions for r in ran) / actions if actions else math.nan,
            plan_ms_median=percentile(plan, 50), plan_ms_p95=percentile(plan, 95),
            errors=len(cell) - len(ran),
        ))
    return out


def compare(
    rows: Sequence[EpisodeRow], protocol: Protocol | None = None, reference: str = REFERENCE
) -> list[ComparisonRow]:
    """Reference policy against every other policy, paired on common seeds per cell."""
    tasks, robots, labels = _order(rows, protocol)
    by_key = {r.key: r for r in rows}
    out = []
    for task in tasks:
        for robot in robots:
            ref = {r.seed: r for r in rows if (r.task, r.robot, r.policy) == (task, robot, reference)}
            if not ref:
                continue
            for label in labels:
                if label == reference:
                    continue
                seeds = sorted(s for s in ref if (task, robot, label, s) in by_key)
                if not seeds:
                    continue
                a = [ref[s].success for s in seeds]
                b = [by_key[(task, robot, label, s)].success for s in seeds]
                out.append(_comparison(task, robot, reference, label, a, b))
    return out


def compare_pooled(
    rows: Sequence[EpisodeRow], protocol: Protocol | None = None, reference: str = REFERENCE,
    min_cells: int = 2,
) -> list[ComparisonRow]:
    """Reference policy against every other policy over all cells at once, paired on (task, robot, seed).

    A cell of 50 seeds cannot show a 5-10 pp difference; the run's cells together can, and
    pooling keeps the pairing, since both policies ran each (task, robot, seed). Empty for
    rows of fewer than ``min_cells`` cells: the report's run of one cell has its per-cell
    comparison already, while a caller that needs the table whole asks for 1.
    """
    _, _, labels = _order(rows, protocol)
    by_key = {r.key: r for r in rows}
    ref = {(r.task, r.robot, r.seed): r for r in rows if r.policy == reference}
    if len({(task, robot) for task, robot, _ in ref}) < min_cells:
        return []
    out = []
    for label in labels:
        keys = sorted(k for k in ref if (k[0], k[1], label, k[2]) in by_key) if label != reference else []
        if keys:
            a = [ref[k].success for k in keys]
            b = [by_key[(k[0], k[1], label, k[2])].success for k in keys]
            out.append(_comparison(POOLED, POOLED, reference, label, a, b))
    return out


def _comparison(task: str, robot: str, reference: str, baseline: str,
                a: Sequence[bool], b: Sequence[bool]) -> ComparisonRow:
    c = compare_success(a, b)
    return ComparisonRow(
        task=task, robot=robot, policy=reference, baseline=baseline, pairs=c.pairs,
        diff=c.diff, ci95=c.ci95, p_mcnemar=c.p_mcnemar, p_ttest=c.p_ttest,
        cohens_h=c.cohens_h, cohens_d=c.cohens_d,
    )


# ---------------------------------------------------------------------- formatting
def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.0f} %"


def _ci(ci: Sequence[float], pct: bool = True) -> str:
    lo, hi = ci
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "-"
    return f"[{100 * lo:.0f}, {100 * hi:.0f}]" if pct else f"[{lo:+.2f}, {hi:+.2f}]"


def _num(x: float, fmt: str = ".2f") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def failure_kind(row: EpisodeRow) -> str:
    """The reason's kind (``budget``, ``policy_stopped``, ``error``, ...) with the first
    condition of success the episode's verdict failed, if any: ``budget (not static)``."""
    kind = (row.failure or "").split(":")[0]
    failed = row.verdict.first_failed() if row.verdict is not None else None
    return f"{kind} ({failed})" if failed else kind


def verdict_table(rows: Sequence[EpisodeRow], protocol: Protocol | None) -> tuple[list[str], list[list[str]]]:
    """Per cell, over the episodes with a verdict: how often the goal held at some decision
    (episodes of runs before that was measured are left out of it) and at the end, and
    the share of goal atoms that held at the end."""
    header = ["task", "robot", "policy", "scored", "success once", "success at end", "goal atoms at end"]
    body = []
    for task, robot, label, cell in _cells(rows, protocol):
        scored = [r.verdict for r in cell if r.verdict is not None]
        if not scored:
            continue
        once = [v.success_once for v in scored if v.success_once is not None]
        atoms = sum(v.goal_atoms for v in scored) / max(1, sum(v.goal_total for v in scored))
        body.append([
            task, robot, label, str(len(scored)),
            _pct(sum(once) / len(once)) if once else "-",
            _pct(sum(v.success_at_end for v in scored) / len(scored)), _pct(atoms),
        ])
    return header, body


def cell_table(cells: Sequence[CellSummary]) -> tuple[list[str], list[list[str]]]:
    header = ["task", "robot", "policy", "trials", "success", "95 % CI", "actions (mean ± sd)",
              "info ratio", "plan ms (median / p95)", "errors"]
    body = [
        [c.task, c.robot, c.policy, str(c.trials), _pct(c.success_rate), _ci(c.ci95),
         f"{_num(c.mean_actions, '.1f')} ± {_num(c.sd_actions, '.1f')}", _num(c.info_ratio),
         f"{_num(c.plan_ms_median, '.1f')} / {_num(c.plan_ms_p95, '.1f')}", str(c.errors)]
        for c in cells
    ]
    return header, body


def comparison_table(comparisons: Sequence[ComparisonRow]) -> tuple[list[str], list[list[str]]]:
    header = ["task", "robot", "policy", "baseline", "pairs", "diff", "95 % CI", "p McNemar",
              "p paired t", "Cohen's h", "Cohen's d_z"]
    body = [
        [c.task, c.robot, c.policy, c.baseline, str(c.pairs), f"{100 * c.diff:+.0f} pp" if math.isfinite(c.diff) else "-",
         _ci(c.ci95), _num(c.p_mcnemar, ".3g"), _num(c.p_ttest, ".3g"), _num(c.cohens_h), _num(c.cohens_d)]
        for c in comparisons
    ]
    return header, body


def pooled_table(comparisons: Sequence[ComparisonRow]) -> tuple[list[str], list[list[str]]]:
    """:func:`comparison_table` with McNemar's p adjusted by Holm over the table's comparisons."""
    header, body = comparison_table(comparisons)
    at = header.index("p McNemar") + 1
    adjusted = holm([c.p_mcnemar for c in comparisons])
    return (header[:at] + ["p Holm"] + header[at:],
            [row[:at] + [_num(p, ".3g")] + row[at:] for row, p in zip(body, adjusted, strict=True)])


def paper_table(cells: Sequence[CellSummary]) -> tuple[list[str], list[list[str]]]:
    """Our success rates next to the paper's, per task and policy (one column per robot);
    a policy the paper reports that this project does not have reads "not built"."""
    from nesy_maniskill.policies import available_policies

    built = set(available_policies())
    robots = list(dict.fromkeys(c.robot for c in cells))
    header = ["task", "policy", "paper", *[f"ours ({r})" for r in robots]]
    body = []
    tasks = list(dict.fromkeys(t for per_task in PAPER_SUCCESS.values() for t in per_task))
    for task in tasks:
        for policy, per_task in PAPER_SUCCESS.items():
            if task not in per_task:
                continue
            ours = []
            for robot in robots:
                cell = next((c for c in cells if (c.task, c.robot, c.policy) == (task, robot, policy)), None)
                missing = "not run" if policy in built else "not built"
                ours.append(missing if cell is None else f"{_pct(cell.success_rate)} {_ci(cell.ci95)} (n={cell.trials})")
            body.append([task, policy, f"{per_task[task]:.0f} %", *ours])
    return header, body


def text_table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A fixed-width table for the terminal."""
    widths = [max(len(str(x)) for x in col) for col in zip(header, *body, strict=True)]
    lines = ["  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)) for row in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)

