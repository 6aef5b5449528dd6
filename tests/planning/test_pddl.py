"""The domain file, problem generation and grounding, checked against pddl and pyperplan."""

from __future__ import annotations

import random

import pddl
import pytest
from pddl.parser.problem import ProblemParser

from nesy_maniskill.planning import (
    DEFAULT_DOMAIN_PATH,
    PlanStatus,
    goal_conflict,
    load_domain,
    make_problem,
    plan,
)
from nesy_maniskill.planning.domain import from_symbolic, to_symbolic
from nesy_maniskill.planning.random_problems import conflicting_goal, random_problem
from nesy_maniskill.planning.task import ground
from nesy_maniskill.symbolic import (
    TABLE,
    ActionKind,
    Clear,
    CloseTo,
    LeftOf,
    On,
    SymbolicAction,
    SymbolicState,
    Touching,
)


def _fact_str(f: tuple[str, ...]) -> str:
    return f"({' '.join(f)})"


def _problems(n: int, seed: int):
    rng = random.Random(seed)
    for i in range(n):
        p = random_problem(rng, 3 + i % 6, goal_size=(1, 3), clear_prob=0.4, table_prob=0.2,
                           hold_prob=0.3)
        objs = p.state.objects
        yield make_problem(p.state, p.goal, p.holding, known=rng.sample(objs, i % 3),
                           must_know=rng.sample(objs, i % 2), name=f"p{i}")


def test_domain_parses_with_pddl_and_pyperplan():
    dom = pddl.parse_domain(str(DEFAULT_DOMAIN_PATH))
    assert dom.name == "stacking"
    assert {a.name for a in dom.actions} == {
        "pick", "place", "place-on-table", "look_closer", "push_obstacle"}
    assert {str(r) for r in dom.requirements} == {":strips", ":typing"}
    from pyperplan.pddl.parser import Parser

    pp = Parser(str(DEFAULT_DOMAIN_PATH)).parse_domain()
    assert set(pp.actions) == {a.name for a in dom.actions}
    assert set(pp.predicates) == {
        "on", "clear", "holding", "handempty", "leftof", "closeto", "touching", "known"}


def test_schema_maps_every_action_to_a_symbolic_action():
    dom = load_domain()
    assert dom is load_domain(DEFAULT_DOMAIN_PATH)  # parsed once per file version
    kinds = set()
    for schema in dom.actions:
        args = tuple(f"o{i}" for i in range(len(schema.params)))
        kinds.add(to_symbolic(schema.name, args).kind)
    assert kinds == set(ActionKind)
    assert to_symbolic("place-on-table", ("a",)) == SymbolicAction(ActionKind.PLACE, ("a", TABLE))
    assert to_symbolic("pick", ("a", "b")) == SymbolicAction(ActionKind.PICK, ("a",))
    with pytest.raises(ValueError, match="no symbolic counterpart"):
        to_symbolic("teleport", ("a",))


def test_from_symbolic_names_the_support_of_a_pick():
    facts = frozenset({("on", "a", "b"), ("on", "b", TABLE)})
    assert from_symbolic(SymbolicAction(ActionKind.PICK, ("a",)), facts) == ("pick", ("a", "b"))
    assert from_symbolic(SymbolicAction(ActionKind.PLACE, ("a", TABLE)), facts) == (
        "place-on-table", ("a",))
    with pytest.raises(ValueError, match="stands on nothing"):
        from_symbolic(SymbolicAction(ActionKind.PICK, ("c",)), facts)


def test_generated_problems_round_trip_through_pddl_package():
    domain = pddl.parse_domain(str(DEFAULT_DOMAIN_PATH))
    for problem in _problems(40, seed=3):
        parsed = ProblemParser()(problem.to_pddl())
        parsed.check(domain)  # types and predicates agree with the domain
        assert {str(o.name) for o in parsed.objects} == set(problem.objects)
        assert {str(f) for f in parsed.init} == {_fact_str(f) for f in problem.init}
        goal = parsed.goal
        goal_atoms = {str(g) for g in getattr(goal, "operands", (goal,))} if problem.goal else set()
        assert goal_atoms == {_fact_str(f) for f in problem.goal}


def test_generated_problems_round_trip_through_pyperplan(pyperplan):
    for problem in _problems(40, seed=4):
        parsed = pyperplan.parse(problem)
        assert set(parsed.objects) == set(problem.objects)
        init = {_fact_str((a.name, *(n for n, _ in a.signature))) for a in parsed.initial_state}
        assert init == {_fact_str(f) for f in problem.init}
        goal = {_fact_str((a.name, *(n for n, _ in a.signature))) for a in parsed.goal}
        assert goal == {_fact_str(f) for f in problem.goal}


def test_unpruned_grounding_matches_pyperplan(pyperplan):
    """Same operators with the same precondition/add/delete facts as pyperplan's grounder."""
    dom = load_domain()
    for problem in _problems(12, seed=5):
        ours = ground(dom, problem, relevance=False)
        theirs = pyperplan.task(problem, prune=False)

        def lists(op, facts=ours.facts):
            return tuple(frozenset(_fact_str(f) for i, f in enumerate(facts) if m >> i & 1)
                         for m in (op.pre, op.add, op.delete))

        assert {str(op): lists(op) for op in ours.operators} == {
            op.name: (op.preconditions, op.add_effects, op.del_effects) for op in theirs.operators}


def test_relevance_prunes_information_actions_unless_known_is_a_goal(pyperplan):
    dom = load_domain()
    rng = random.Random(6)
    for _ in range(10):
        p = random_problem(rng, 5)
        plain = ground(dom, make_problem(p.state, p.goal, p.holding))
        assert {op.name for op in plain.operators} == {"pick", "place", "place-on-table"}
        target = rng.choice(p.state.objects)
        informed = make_problem(p.state, p.goal, p.holding, must_know=[target])
        task = ground(dom, informed)
        info = {str(op) for op in task.operators if op.name in ("look_closer", "push_obstacle")}
        assert f"(look_closer {target})" in info
        assert all(op.endswith(f" {target})") for op in info)
        # pyperplan keeps operators that only delete relevant facts; ours is a subset
        assert {str(op) for op in task.operators} <= {
            op.name for op in pyperplan.task(informed).operators}


def test_state_completion_puts_unsupported_objects_on_the_table():
    state = SymbolicState.from_atoms(
        ("a", "b", "c", "d"),
        [On("a", "b"), Clear("a"), LeftOf("c", "b"), CloseTo("b", "c"), Touching("a", "b")],
    )
    p = make_problem(state, [On("c", "a"), Clear("b"), On("a", TABLE)], holding="d",
                     known=["c"], must_know=["b"])
    assert p.init == {
        ("on", "a", "b"), ("on", "b", TABLE), ("on", "c", TABLE), ("clear", "a"),
        ("clear", "c"), ("clear", TABLE), ("holding", "d"), ("leftof", "c", "b"),
        ("closeto", "b", "c"), ("touching", "a", "b"), ("known", "c"),
    }
    assert p.goal == {("on", "c", "a"), ("clear", "b"), ("on", "a", TABLE), ("known", "b")}
    assert "(holding d)" in p.to_pddl() and "(handempty)" not in p.to_pddl()


@pytest.mark.parametrize(
    ("objects", "atoms", "holding", "goal", "message"),
    [
        (("a", "b"), [On("a", "b"), On("b", "a")], None, [], "cycle"),
        (("a", "b", "c"), [On("a", "b"), On("a", "c")], None, [], "on both"),
        (("a", "b", "c"), [On("a", "c"), On("b", "c")], None, [], "both 'a' and 'b' on"),
        (("a", "b"), [On("a", "b"), Clear("b")], None, [], "Clear"),
        (("a", "b"), [On("a", "b")], "a", [], "held"),
        (("a", "b"), [], "z", [], "held object"),
        (("a", "b"), [], None, [LeftOf("a", "b")], "goals may only use"),
        (("a", "b"), [], None, [On("a", "z")], "unknown objects"),
        (("a", "table"), [], None, [], "table constant"),
        (("a", "2b"), [], None, [], "not a PDDL name"),
        (("ab", "AB"), [], None, [], "clash"),
    ],
)
def test_bad_states_and_goals_raise_clear_errors(objects, atoms, holding, goal, message):
    state = SymbolicState(objects, frozenset(atoms))
    with pytest.raises(ValueError, match=message):
        make_problem(state, goal, holding)


def test_unknown_must_know_object_raises():
    state = SymbolicState.from_atoms(("a", "b"), [])
    with pytest.raises(ValueError, match="must_know names unknown objects"):
        make_problem(state, [], must_know=["q"])


def test_goal_conflicts_are_detected_and_consistent_goals_pass():
    rng = random.Random(7)
    objects = tuple(f"o{i}" for i in range(6))
    state = SymbolicState.from_atoms(objects, [])
    for _ in range(50):
        assert goal_conflict(make_problem(state, conflicting_goal(rng, objects))) is not None
    assert "cycle" in goal_conflict(make_problem(state, [On("o0", "o1"), On("o1", "o0")]))
    assert "clear" in goal_conflict(make_problem(state, [On("o0", "o1"), Clear("o1")]))
    for _ in range(50):
        p = random_problem(rng, 6, goal_size=(1, 4), clear_prob=0.5, table_prob=0.3)
        assert goal_conflict(make_problem(p.state, p.goal, p.holding)) is None


def _edited_domain(tmp_path, old: str, new: str):
    text = DEFAULT_DOMAIN_PATH.read_text()
    assert old in text
    path = tmp_path / "edited.pddl"
    path.write_text(text.replace(old, new))
    return path


def test_an_edited_domain_file_is_planned_with(tmp_path):
    """Dropping both information actions makes (known x) goals unreachable, and search says so."""
    start = DEFAULT_DOMAIN_PATH.read_text().index("  (:action look_closer")
    end = DEFAULT_DOMAIN_PATH.read_text().rindex(")")
    path = _edited_domain(tmp_path, DEFAULT_DOMAIN_PATH.read_text()[start:end], "")
    assert {a.name for a in load_domain(path).actions} == {"pick", "place", "place-on-table"}
    state = SymbolicState.from_atoms(("a", "b", "c"), [On("a", "b")])
    stuck = plan(state, (On("b", "c"),), must_know=("c",), domain=path)
    assert stuck.status is PlanStatus.UNSOLVABLE and stuck.expanded > 1
    done = plan(state, (On("b", "c"),), known=("c",), must_know=("c",), domain=path)
    assert done.solved and len(done.plan) == 4


def test_domains_outside_the_supported_fragment_are_refused(tmp_path):
    path = _edited_domain(
        tmp_path, "(:requirements :strips :typing)",
        "(:requirements :strips :typing :negative-preconditions)",
    )
    path.write_text(path.read_text().replace(
        ":precondition (holding ?x)", ":precondition (and (holding ?x) (not (known ?x)))"))
    with pytest.raises(ValueError, match="only positive atoms"):
        load_domain(path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_domain(tmp_path / "missing.pddl")
