"""A* and greedy best-first search over a bitset :class:`Task`, with time and node limits.

Both searches keep, per state, the cheapest known cost and the operator that reached
it; the open list is a binary heap. A* orders by ``(f, h, newest first)``: among equal
``f`` the node closest to the goal goes first, and among those the newest, so plateaus
of equally good nodes (common in blocks world, where many places cost the same) are
left depth-first instead of being swept breadth-first. Tie-breaking never changes
optimality, only which optimal plan is found and how fast. A* re-opens a state when a
cheaper path to it turns up, so plans stay optimal even if a heuristic is admissible
but not consistent.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from nesy_maniskill.planning.task import Operator, Task

Heuristic = Callable[[int], float]


class PlanStatus(StrEnum):
    SOLVED = "solved"
    UNSOLVABLE = "unsolvable"  # proven: no plan exists
    TIMEOUT = "timeout"  # the time or node budget ran out before a plan or a proof


@dataclass(frozen=True)
class SearchResult:
    status: PlanStatus
    operators: tuple[Operator, ...]  # empty unless solved
    expanded: int
    generated: int
    ms: float


def astar(
    task: Task, h: Heuristic, *, timeout_s: float | None = 1.0, max_expansions: int = 1_000_000
) -> SearchResult:
    """Optimal search (given an admissible ``h``); ``timeout_s=None``: expansions bound it alone."""
    return _search(task, h, timeout_s, max_expansions, greedy=False)


def greedy(
    task: Task, h: Heuristic, *, timeout_s: float | None = 1.0, max_expansions: int = 1_000_000
) -> SearchResult:
    """Greedy best-first search: orders by ``h`` alone; fast, plans not necessarily optimal."""
    return _search(task, h, timeout_s, max_expansions, greedy=True)


def _search(
    task: Task, h: Heuristic, timeout_s: float | None, max_expansions: int, greedy: bool
) -> SearchResult:
    if (timeout_s is not None and timeout_s <= 0) or max_expansions <= 0:
        raise ValueError(f"timeout_s and max_expansions must be positive, got {timeout_s}, "
                         f"{max_expansions}")
    t0 = time.perf_counter()
    deadline = math.inf if timeout_s is None else t0 + timeout_s
    goal = task.goal
    table, key_mask, unkeyed = task.table, task.key_mask, task.unkeyed
    init = task.init
    best_g = {init: 0}
    parent: dict[int, tuple[int, Operator] | None] = {init: None}
    h0 = h(init)
    expanded = generated = 0
    if h0 == math.inf:
        return SearchResult(PlanStatus.UNSOLVABLE, (), 0, 0, _ms(t0))
    heap: list[tuple[float, float, int, int, int]] = [(h0, h0, 0, 0, init)]
    tie = 0
    pop, push, perf = heapq.heappop, heapq.heappush, time.perf_counter
    while heap:
        _, _, _, g, s = pop(heap)
        if g > best_g[s]:
            continue  # stale entry: a cheaper path to s was found after it was queued
        if s & goal == goal:
            return SearchResult(PlanStatus.SOLVED, _extract(parent, s), expanded, generated,
                                _ms(t0))
        if expanded >= max_expansions or (deadline < math.inf and perf() > deadline):
            return SearchResult(PlanStatus.TIMEOUT, (), expanded, generated, _ms(t0))
        expanded += 1
        ng = g + 1
        x = s & key_mask
        groups = [unkeyed] if unkeyed else []
        while x:
            low = x & -x
            x ^= low
            groups.append(table[low.bit_length()])
        for entries in groups:
            for pre, keep, add, op in entries:
                if s & pre != pre:
                    continue
                t = (s & keep) | add
                old = best_g.get(t)
                if old is not None and (greedy or old <= ng):
                    continue
                ht = h(t)
                if ht == math.inf:
                    continue
                best_g[t] = ng
                parent[t] = (s, op)
                generated += 1
                tie -= 1
                push(heap, (ht if greedy else ng + ht, ht, tie, ng, t))
    return SearchResult(PlanStatus.UNSOLVABLE, (), expanded, generated, _ms(t0))


def _extract(parent: dict[int, tuple[int, Operator] | None], s: int) -> tuple[Operator, ...]:
    ops = []
    link = parent[s]
    while link is not None:
        s, op = link
        ops.append(op)
        link = parent[s]
    return tuple(reversed(ops))


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0
