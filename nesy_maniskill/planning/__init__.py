"""Symbolic planning: the stacking PDDL domain, problem generation, grounding and search.

Policies call :func:`plan` with a certain symbolic state and goal atoms and get a
:class:`PlanResult`; :func:`apply` / :func:`expected_effects` predict what each planned
action should change, for execution monitoring.
"""

from nesy_maniskill.planning.domain import DEFAULT_DOMAIN_PATH, DomainSchema, load_domain
from nesy_maniskill.planning.planner import (
    ALGORITHMS,
    HEURISTICS,
    PlanResult,
    applicable,
    apply,
    expected_effects,
    plan,
    simulate,
)
from nesy_maniskill.planning.problem import Problem, goal_conflict, make_problem
from nesy_maniskill.planning.search import PlanStatus

__all__ = [
    "ALGORITHMS",
    "DEFAULT_DOMAIN_PATH",
    "HEURISTICS",
    "DomainSchema",
    "PlanResult",
    "PlanStatus",
    "Problem",
    "applicable",
    "apply",
    "expected_effects",
    "goal_conflict",
    "load_domain",
    "make_problem",
    "plan",
    "simulate",
]
