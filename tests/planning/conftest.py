"""pyperplan as an independent oracle: parses our PDDL text, grounds it, solves and validates."""

from __future__ import annotations

import logging
import signal
from pathlib import Path

import pytest
from pyperplan import grounding
from pyperplan.heuristics.lm_cut import LmCutHeuristic
from pyperplan.pddl.parser import Parser
from pyperplan.search import astar_search

from nesy_maniskill.planning import DEFAULT_DOMAIN_PATH, Problem
from nesy_maniskill.symbolic import TABLE, ActionKind, SymbolicAction


class OracleTimeout(Exception):
    pass


class Pyperplan:
    """Runs pyperplan on the text our problem generator writes (never on our grounding)."""

    Timeout = OracleTimeout

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        logging.getLogger().setLevel(logging.WARNING)  # pyperplan logs every search at INFO

    def parse(self, problem: Problem):
        path = self.workdir / f"{problem.name}.pddl"
        path.write_text(problem.to_pddl())
        parser = Parser(str(DEFAULT_DOMAIN_PATH), str(path))
        return parser.parse_problem(parser.parse_domain())

    def task(self, problem: Problem, *, prune: bool = True):
        return grounding.ground(self.parse(problem), remove_irrelevant_operators=prune)

    def solve(self, problem: Problem, timeout_s: float | None = None) -> list[str] | None:
        """Operator names of an optimal plan (A* + LM-cut), ``None`` if unsolvable."""
        task = self.task(problem)

        def on_alarm(signum, frame):
            raise OracleTimeout

        if timeout_s is not None:
            old = signal.signal(signal.SIGALRM, on_alarm)
            signal.setitimer(signal.ITIMER_REAL, timeout_s)
        try:
            plan = astar_search(task, LmCutHeuristic(task))
        finally:
            if timeout_s is not None:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, old)
        return None if plan is None else [op.name for op in plan]

    def validate(self, problem: Problem, actions: list[SymbolicAction]) -> bool:
        """Whether ``actions`` is applicable step by step and reaches the goal in pyperplan."""
        task = self.task(problem, prune=False)
        state = task.initial_state
        for action in actions:
            prefix = _pddl_prefix(action)
            ops = [op for op in task.operators
                   if op.name.startswith(prefix) and op.applicable(state)]
            if len(ops) != 1:
                return False
            state = ops[0].apply(state)
        return task.goal_reached(state)


def _pddl_prefix(action: SymbolicAction) -> str:
    a = action.args
    if action.kind is ActionKind.PICK:
        return f"(pick {a[0]} "
    if action.kind is ActionKind.PLACE:
        return f"(place-on-table {a[0]})" if a[1] == TABLE else f"(place {a[0]} {a[1]})"
    return f"({action.kind.value} {' '.join(a)})"


@pytest.fixture(scope="session")
def pyperplan(tmp_path_factory) -> Pyperplan:
    return Pyperplan(tmp_path_factory.mktemp("pddl"))
