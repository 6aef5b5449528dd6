"""The benchmark oracle's hand-written plan, on hand-written symbolic states."""

import numpy as np

from nesy_maniskill.skills.oracle import next_move
from nesy_maniskill.symbolic.actions import TABLE
from nesy_maniskill.symbolic.atoms import Clear, On, Relation, SymbolicState
from nesy_maniskill.tasks.scenes import GoalTemplate, sample_scene

OBJECTS = ("a", "b", "c", "d", "e")


def _state(*ons, objects=OBJECTS):
    return SymbolicState.from_atoms(objects, [On(x, y) for x, y in ons])


def _run(start, goal, limit=10, objects=OBJECTS):
    """Apply moves to a symbolic world until the plan stops; return the moves and final state."""
    on = dict(start)
    moves = []
    for _ in range(limit):
        move = next_move(_state(*on.items(), objects=objects), goal)
        if move is None:
            return moves, on
        obj, dest = move
        assert obj not in on.values(), f"{move}: {obj} has something on it"
        if dest != TABLE:
            assert dest not in on.values(), f"{move}: {dest} is covered"
        on.pop(obj, None)
        if dest != TABLE:
            on[obj] = dest
        moves.append(move)
    raise AssertionError(f"no end after {limit} moves: {moves}")


def _holds(on, goal, objects=OBJECTS):
    clear = set(objects) - set(on.values())
    return all(
        (g.relation is Relation.ON and on.get(g.args[0]) == g.args[1])
        or (g.relation is Relation.CLEAR and g.args[0] in clear)
        for g in goal
    )


def test_goal_already_holding_needs_no_move():
    assert next_move(_state(("a", "b")), (On("a", "b"),)) is None


def test_tower_is_built_bottom_up():
    goal = (On("a", "b"), On("b", "c"))
    moves, on = _run({}, goal)
    assert moves == [("b", "c"), ("a", "b")]
    assert _holds(on, goal)


def test_what_covers_a_support_is_moved_away_first():
    goal = (On("a", "b"), On("b", "c"))
    moves, on = _run({"a": "c"}, goal)  # a sits on the tower's base
    assert moves[0] == ("a", TABLE)
    assert _holds(on, goal)


def test_clear_goals_come_first_and_a_cover_goes_straight_to_its_goal():
    goal = (Clear("d"), On("b", "c"))
    moves, on = _run({"b": "d"}, goal)  # b covers d and must end on c anyway
    assert moves == [("b", "c")]
    assert _holds(on, goal)


def test_clear_goal_is_not_buried_by_the_tower():
    # b stands on d, d must end clear, and a goes on b: clearing d first avoids a loop
    goal = (Clear("d"), On("a", "b"))
    moves, on = _run({"b": "d"}, goal)
    assert moves[0] == ("b", TABLE)
    assert _holds(on, goal)


def test_deep_goal_with_stacked_distractors():
    goal = (On("a", "b"), On("c", "d"), On("d", "e"))
    moves, on = _run({"e": "a", "b": "c"}, goal)
    assert _holds(on, goal)
    assert len(moves) <= 5


def test_plan_reaches_every_sampled_task_goal():
    """On the task samplers' own scenes the plan always ends with the goal true, quickly."""
    templates = {"On(A,B), On(B,C)": (3, 6), "On(A,B), On(C,D), On(D,E)": (5, 8), "Clear(A), On(B,C)": (4, 7)}
    rng = np.random.default_rng(0)
    for text, n in templates.items():
        template = GoalTemplate.parse(text)
        for _ in range(150):
            layout = sample_scene(rng, n, template, prestack_prob=0.7)
            names = layout.names
            start = {o.name: o.support for o in layout.objects if o.support is not None}
            moves, on = _run(start, layout.goal, objects=names)
            assert _holds(on, layout.goal, objects=names), (text, start, layout.goal, moves)
            assert len(moves) <= 2 * len(template.atoms) + 2
