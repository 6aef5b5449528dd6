"""Search: optimal against pyperplan's A*, valid, admissible, and honest about failure."""

from __future__ import annotations

import random

import pytest

from nesy_maniskill.planning import PlanStatus, load_domain, make_problem, plan
from nesy_maniskill.planning.heuristics import BlocksLowerBound, HMax
from nesy_maniskill.planning.random_problems import conflicting_goal, random_problem
from nesy_maniskill.planning.search import astar, greedy
from nesy_maniskill.planning.task import ground
from nesy_maniskill.symbolic import Clear, On, SymbolicState


def _random_case(rng: random.Random, n: int):
    """A random problem with held blocks, table and clear goals (1-4 atoms).

    Up to 4 objects a quarter of the problems also ask for 1-2 objects to be known;
    larger ones do not, because pyperplan's LM-cut A* needs minutes on some of those.
    """
    p = random_problem(rng, n, goal_size=(1, 3), clear_prob=0.4, table_prob=0.2, hold_prob=0.3)
    know = n <= 4 and rng.random() < 0.25
    must_know = tuple(rng.sample(p.state.objects, rng.randint(1, 2))) if know else ()
    return p, must_know


def _compare_with_oracle(pyperplan, n: int, count: int, seed: int, timeout_s=None) -> int:
    rng = random.Random(seed)
    compared = 0
    for _ in range(count):
        p, must_know = _random_case(rng, n)
        problem = make_problem(p.state, p.goal, p.holding, must_know=must_know)
        ours = plan(p.state, p.goal, p.holding, must_know=must_know, timeout_s=30.0)
        assert ours.solved and ours.optimal, (ours, p)
        assert pyperplan.validate(problem, list(ours.plan)), (ours.plan, p)
        if not must_know:
            assert not any(a.kind.informative for a in ours.plan)
        try:
            theirs = pyperplan.solve(problem, timeout_s=timeout_s)
        except pyperplan.Timeout:
            continue
        assert theirs is not None
        assert len(ours.plan) == len(theirs), (p, must_know, ours.plan, theirs)
        compared += 1
    return compared


@pytest.mark.parametrize(("n", "count"), [(3, 80), (4, 80), (5, 60), (6, 50), (7, 40)])
def test_astar_plan_lengths_equal_pyperplan_astar_lmcut(pyperplan, n, count):
    assert _compare_with_oracle(pyperplan, n, count, seed=100 + n) == count


@pytest.mark.slow
@pytest.mark.parametrize(("n", "count"), [(8, 16), (9, 10), (10, 8)])
def test_astar_matches_pyperplan_on_larger_problems(pyperplan, n, count):
    """pyperplan's LM-cut A* takes from 0.1 s to minutes here, so each run is capped at 20 s."""
    compared = _compare_with_oracle(pyperplan, n, count, seed=200 + n, timeout_s=20.0)
    assert compared >= count // 2, f"pyperplan finished only {compared} of {count} in time"


def test_blocks_bound_never_exceeds_the_remaining_cost_along_optimal_plans(pyperplan):
    """Admissibility checked directly: at every state of an optimal plan, h <= steps left."""
    dom = load_domain()
    rng = random.Random(11)
    for _ in range(60):
        p, must_know = _random_case(rng, rng.randint(3, 6))
        problem = make_problem(p.state, p.goal, p.holding, must_know=must_know)
        task = ground(dom, problem)
        h = BlocksLowerBound(task, problem.objects)
        names = pyperplan.solve(problem)
        by_name = {str(op): op for op in task.operators}
        s = task.init
        for k, name in enumerate(names):
            assert h(s) <= len(names) - k, (p, names, k)
            op = by_name[name]
            assert s & op.pre == op.pre
            s = (s & ~op.delete) | op.add
        assert task.goal_reached(s) and h(s) == 0


def test_successor_generator_agrees_with_testing_every_operator():
    dom = load_domain()
    rng = random.Random(12)
    for _ in range(20):
        p, must_know = _random_case(rng, rng.randint(3, 7))
        task = ground(dom, make_problem(p.state, p.goal, p.holding, must_know=must_know))
        s = task.init
        for _ in range(15):
            brute = {op for op in task.operators if s & op.pre == op.pre}
            succ = dict(task.successors(s))
            assert set(succ) == brute
            op = rng.choice(sorted(brute, key=str))
            assert succ[op] == (s & ~op.delete) | op.add
            s = succ[op]


def test_hmax_astar_finds_plans_as_short_as_the_blocks_bound():
    dom = load_domain()
    rng = random.Random(13)
    for _ in range(25):
        p, must_know = _random_case(rng, rng.randint(3, 5))
        problem = make_problem(p.state, p.goal, p.holding, must_know=must_know)
        task = ground(dom, problem)
        a = astar(task, BlocksLowerBound(task, problem.objects))
        b = astar(task, HMax(task), timeout_s=30.0)
        assert a.status == b.status == PlanStatus.SOLVED
        assert len(a.operators) == len(b.operators)
        assert b.expanded >= a.expanded  # the blocks bound dominates h_max here


def test_greedy_plans_are_valid_but_never_shorter_than_optimal(pyperplan):
    rng = random.Random(14)
    for _ in range(40):
        p, must_know = _random_case(rng, rng.randint(3, 8))
        problem = make_problem(p.state, p.goal, p.holding, must_know=must_know)
        g = plan(p.state, p.goal, p.holding, must_know=must_know, algorithm="greedy")
        a = plan(p.state, p.goal, p.holding, must_know=must_know)
        assert g.solved and not g.optimal
        assert pyperplan.validate(problem, list(g.plan))
        assert len(g.plan) >= len(a.plan)


def test_conflicting_goals_are_unsolvable_and_pyperplan_agrees(pyperplan):
    rng = random.Random(15)
    for _ in range(12):
        p = random_problem(rng, 3, hold_prob=0.3)
        goal = conflicting_goal(rng, p.state.objects)
        result = plan(p.state, goal, p.holding)
        assert result.status is PlanStatus.UNSOLVABLE and not result.plan and result.reason
        assert pyperplan.solve(make_problem(p.state, goal, p.holding)) is None


@pytest.mark.parametrize("heuristic", ["blocks", "hmax"])
def test_exhaustive_search_proves_unsolvability_without_the_goal_check(heuristic):
    """Searching the whole (small) state space reaches the same verdict as goal_conflict."""
    dom = load_domain()
    state = SymbolicState.from_atoms(("a", "b", "c"), [On("a", "b")])
    for goal in [(On("a", "b"), On("b", "a")), (On("a", "c"), On("b", "c")), (On("a", "b"),
                                                                             Clear("b"))]:
        problem = make_problem(state, goal)
        task = ground(dom, problem)
        h = BlocksLowerBound(task, problem.objects) if heuristic == "blocks" else HMax(task)
        for search in (astar, greedy):
            result = search(task, h)
            assert result.status is PlanStatus.UNSOLVABLE and not result.operators
            assert result.expanded > 1


def test_budgets_that_run_out_report_timeout():
    rng = random.Random(16)
    p = random_problem(rng, 10, goal_size=(3, 3))
    full = plan(p.state, p.goal)
    assert full.solved and full.expanded > 2
    by_nodes = plan(p.state, p.goal, max_expansions=1)
    assert by_nodes.status is PlanStatus.TIMEOUT and not by_nodes.plan
    assert by_nodes.expanded == 1 and "budget" in by_nodes.reason
    by_time = plan(p.state, p.goal, timeout_s=1e-9)
    assert by_time.status is PlanStatus.TIMEOUT and not by_time.plan
    with pytest.raises(ValueError, match="positive"):
        astar(ground(load_domain(), make_problem(p.state, p.goal)), lambda s: 0, timeout_s=0)


def test_goal_that_already_holds_needs_no_action():
    state = SymbolicState.from_atoms(("a", "b"), [On("a", "b"), Clear("a")])
    result = plan(state, (On("a", "b"), Clear("a")))
    assert result.solved and result.plan == () and result.expanded == 0


def test_information_actions_are_planned_only_for_must_know_objects():
    state = SymbolicState.from_atoms(("a", "b", "c"), [On("a", "b")])
    result = plan(state, (), must_know=("c",))
    assert result.solved and len(result.plan) == 1 and result.plan[0].kind.informative
    assert result.plan[0].args[-1] == "c"
    # the gripper must be free to look or push: a held block goes down first
    held = plan(SymbolicState.from_atoms(("a", "b", "c"), []), (), holding="a", must_know=("c",))
    assert [a.kind.value for a in held.plan] == ["place", "look_closer"]
    assert plan(state, (), known=("c",), must_know=("c",)).plan == ()


def test_bad_algorithm_or_heuristic_names_raise():
    state = SymbolicState.from_atoms(("a", "b"), [])
    with pytest.raises(ValueError, match="valid: \\('astar', 'greedy'\\)"):
        plan(state, (On("a", "b"),), algorithm="dijkstra")
    with pytest.raises(ValueError, match="valid: \\('blocks', 'hmax'\\)"):
        plan(state, (On("a", "b"),), heuristic="ff")
