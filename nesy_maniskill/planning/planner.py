"""The planning entry points policies call: :func:`plan` and the plan simulators.

:func:`plan` turns a certain :class:`SymbolicState` and goal atoms into a stacking
problem, refuses goals that break the blocks-world invariants (see
:func:`~nesy_maniskill.planning.problem.goal_conflict`), grounds the PDDL domain and
searches. :func:`applicable`, :func:`apply`, :func:`expected_effects` and
:func:`simulate` run single actions through the same PDDL domain, so a policy can
predict what each step of a plan should change and monitor execution against it.
Predictions are read back into atoms with the project's definitions
(:func:`~nesy_maniskill.planning.problem.atoms_of`); pick and place predict ``On`` and
``Clear`` only, because where a placed block ends up relative to the others
(``LeftOf``, ``CloseTo``, ``Touching``) is the skills' business, not the planner's.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from nesy_maniskill.planning.domain import (
    DomainSchema,
    Fact,
    from_symbolic,
    load_domain,
    to_symbolic,
)
from nesy_maniskill.planning.heuristics import BlocksLowerBound, HMax
from nesy_maniskill.planning.problem import Problem, atoms_of, goal_conflict, make_problem
from nesy_maniskill.planning.search import PlanStatus, astar, greedy
from nesy_maniskill.planning.task import ground, without
from nesy_maniskill.symbolic.actions import SymbolicAction
from nesy_maniskill.symbolic.atoms import GroundAtom, SymbolicState

ALGORITHMS = ("astar", "greedy")
HEURISTICS = ("blocks", "hmax")


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one planning call.

    ``plan`` is empty unless ``status`` is solved. ``ms`` covers the whole call
    (problem building, grounding and search); ``reason`` says why a problem is
    unsolvable or which budget ran out.
    """

    plan: tuple[SymbolicAction, ...]
    status: PlanStatus
    expanded: int
    generated: int
    ms: float
    algorithm: str
    reason: str = ""

    @property
    def solved(self) -> bool:
        return self.status is PlanStatus.SOLVED

    @property
    def optimal(self) -> bool:
        """True when the plan is provably shortest (A* with an admissible heuristic)."""
        return self.solved and self.algorithm == "astar"


def plan(
    state: SymbolicState,
    goal: Sequence[GroundAtom],
    holding: str | None = None,
    *,
    algorithm: str = "astar",
    heuristic: str = "blocks",
    known: Iterable[str] = (),
    must_know: Iterable[str] = (),
    barred: Iterable[SymbolicAction] = (),
    timeout_s: float | None = 1.0,
    max_expansions: int = 200_000,
    domain: DomainSchema | str | Path | None = None,
) -> PlanResult:
    """Plan from ``state`` (its certain atoms) with ``holding`` in the gripper to ``goal``.

    ``algorithm`` is ``"astar"`` (optimal) or ``"greedy"``; ``heuristic`` is ``"blocks"``
    (fast, stacking-specific) or ``"hmax"`` (generic, for edited domains). ``known`` /
    ``must_know`` are objects already known / to be made known (see
    :func:`~nesy_maniskill.planning.problem.make_problem`); without ``must_know`` the
    information actions are pruned and never planned. ``barred`` actions appear nowhere in
    the plan (a policy passes what the skills refused on the present estimates, so the
    planner finds another order or support, or reports the goal unsolvable without them).
    A budget (``timeout_s`` over the whole call, ``max_expansions`` over the search) that
    runs out gives status timeout; ``timeout_s=None`` sets no clock, so the same problem
    plans the same however loaded the machine is.
    """
    t0 = time.perf_counter()
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; valid: {ALGORITHMS}")
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown heuristic {heuristic!r}; valid: {HEURISTICS}")
    dom = domain if isinstance(domain, DomainSchema) else load_domain(domain)
    problem = make_problem(state, goal, holding, known=known, must_know=must_know)
    conflict = goal_conflict(problem)
    if conflict is not None:
        return PlanResult((), PlanStatus.UNSOLVABLE, 0, 0, _ms(t0), algorithm, conflict)
    task = ground(dom, problem)
    barred = frozenset(barred)
    if barred:
        task = without(task, lambda op: to_symbolic(op.name, op.args) in barred)
    h = BlocksLowerBound(task, problem.objects) if heuristic == "blocks" else HMax(task)
    left = None if timeout_s is None else timeout_s - (time.perf_counter() - t0)
    if left is not None and left <= 0:
        return PlanResult((), PlanStatus.TIMEOUT, 0, 0, _ms(t0), algorithm,
                          f"grounding alone took longer than {timeout_s} s")
    search = astar if algorithm == "astar" else greedy
    res = search(task, h, timeout_s=left, max_expansions=max_expansions)
    budget = f"{max_expansions} expansions" if timeout_s is None else f"{timeout_s} s or {max_expansions} expansions"
    reason = {
        PlanStatus.SOLVED: "",
        PlanStatus.UNSOLVABLE: "search exhausted every reachable state"
        + (f" without the barred {sorted(map(str, barred))}" if barred else ""),
        PlanStatus.TIMEOUT: f"budget ran out ({budget})",
    }[res.status]
    actions = tuple(to_symbolic(op.name, op.args) for op in res.operators)
    return PlanResult(actions, res.status, res.expanded, res.generated, _ms(t0), algorithm,
                      reason)


def applicable(
    action: SymbolicAction, state: SymbolicState, holding: str | None = None,
    *, domain: DomainSchema | str | Path | None = None,
) -> bool:
    """Whether the domain allows ``action`` in ``state`` with ``holding`` in the gripper."""
    try:
        _step(action, state, holding, domain)
    except ValueError:
        return False
    return True


def expected_effects(
    action: SymbolicAction, state: SymbolicState, holding: str | None = None,
    *, domain: DomainSchema | str | Path | None = None,
) -> tuple[frozenset[GroundAtom], frozenset[GroundAtom]]:
    """The atoms ``action`` should make true and false: ``(add, delete)``.

    E.g. ``pick(a)`` with a on b: add ``Clear(b)``, delete ``On(a, b)``; ``place(a, c)``:
    add ``On(a, c)``, delete ``Clear(c)``. Raises ``ValueError`` if not applicable.
    """
    problem, after = _step(action, state, holding, domain)
    before = atoms_of(problem.objects, problem.init)
    now = atoms_of(problem.objects, after)
    return now - before, before - now


def apply(
    action: SymbolicAction, state: SymbolicState, holding: str | None = None,
    *, domain: DomainSchema | str | Path | None = None,
) -> tuple[SymbolicState, str | None]:
    """The predicted ``(state, holding)`` after ``action``; raises ``ValueError`` if not applicable.

    ``On`` and ``Clear`` of the result are the planner's completed view (Clear derived
    from On, as the planner assumed); the scene relations carry over unless the action
    predicts their change.
    """
    problem, after = _step(action, state, holding, domain)
    held = next((f[1] for f in after if f[0] == "holding"), None)
    return SymbolicState(problem.objects, atoms_of(problem.objects, after)), held


def simulate(
    actions: Iterable[SymbolicAction], state: SymbolicState, holding: str | None = None,
    *, domain: DomainSchema | str | Path | None = None,
) -> list[tuple[SymbolicState, str | None]]:
    """The predicted ``(state, holding)`` after each action of a plan, in order."""
    out = []
    for action in actions:
        state, holding = apply(action, state, holding, domain=domain)
        out.append((state, holding))
    return out


def _step(
    action: SymbolicAction, state: SymbolicState, holding: str | None,
    domain: DomainSchema | str | Path | None,
) -> tuple[Problem, frozenset[Fact]]:
    dom = domain if isinstance(domain, DomainSchema) else load_domain(domain)
    problem = make_problem(state, (), holding)
    for o in action.args:
        if o not in problem.objects and o not in dom.constants:
            raise ValueError(f"{action}: unknown object {o!r}; objects are {problem.objects}")
    name, args = from_symbolic(action, problem.init)
    schema = next((a for a in dom.actions if a.name == name), None)
    if schema is None:
        raise ValueError(f"{action}: domain {dom.name!r} has no action {name!r}")
    binding = {v: a for (v, _), a in zip(schema.params, args, strict=True)}

    def sub(lits: tuple[Fact, ...]) -> set[Fact]:
        return {(f[0], *(binding.get(x, x) for x in f[1:])) for f in lits}

    missing = sub(schema.pre) - problem.init
    if missing:
        raise ValueError(f"{action} is not applicable: {sorted(missing)} do not hold")
    add = sub(schema.add)
    return problem, frozenset((problem.init - (sub(schema.delete) - add)) | add)


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0
