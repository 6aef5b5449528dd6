"""Seeded random stacking problems for the planner's tests and benchmark.

Initial scenes are random forests of stacks laid out in a row, with the scene
relations (``LeftOf``, ``CloseTo``, ``Touching``) the layout implies, so problems
carry the same kinds of atoms a thresholded perception state does. Goals are atoms
sampled from a second random configuration, so they are always jointly satisfiable
(use :func:`conflicting_goal` for unsolvable ones).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from nesy_maniskill.symbolic.actions import TABLE
from nesy_maniskill.symbolic.atoms import (
    Clear,
    CloseTo,
    GroundAtom,
    LeftOf,
    On,
    Relation,
    SymbolicState,
    Touching,
)

STACK_PITCH = 0.12  # metres between neighbouring stacks; CloseTo reaches 0.15 m


@dataclass(frozen=True)
class RandomProblem:
    state: SymbolicState
    goal: tuple[GroundAtom, ...]
    holding: str | None


def random_stacks(rng: random.Random, objects: list[str], p_new: float) -> list[list[str]]:
    """A random configuration, stacks listed bottom-up; each block opens a new stack
    with probability ``p_new`` and otherwise lands on top of a random existing one."""
    order = list(objects)
    rng.shuffle(order)
    stacks: list[list[str]] = []
    for o in order:
        if not stacks or rng.random() < p_new:
            stacks.append([o])
        else:
            rng.choice(stacks).append(o)
    return stacks


def scene_state(objects: tuple[str, ...], stacks: list[list[str]]) -> SymbolicState:
    """The certain state of ``stacks`` placed ``STACK_PITCH`` apart along +y."""
    atoms: set[GroundAtom] = set()
    where = {o: k for k, stack in enumerate(stacks) for o in stack}
    for stack in stacks:
        for low, high in zip(stack, stack[1:], strict=False):
            atoms.update((On(high, low), Touching(high, low), Touching(low, high)))
        atoms.add(Clear(stack[-1]))
    for a in where:
        for b in where:
            if a == b:
                continue
            gap = abs(where[a] - where[b]) * STACK_PITCH
            if gap < 0.15:
                atoms.add(CloseTo(a, b))
            if where[a] > where[b]:
                atoms.add(LeftOf(a, b))
    return SymbolicState.from_atoms(objects, atoms)


def random_problem(
    rng: random.Random,
    n_objects: int,
    *,
    goal_size: tuple[int, int] = (2, 3),
    clear_prob: float = 0.3,
    table_prob: float = 0.0,
    hold_prob: float = 0.0,
) -> RandomProblem:
    """A problem over ``o0..o{n-1}`` whose goal does not already hold.

    The goal has ``goal_size[0]..goal_size[1]`` ``On`` atoms (fewer if the target has
    fewer) of a random target configuration, ``On(x, table)`` for each of its bottoms
    with probability ``table_prob`` among them, plus, with probability ``clear_prob``,
    a ``Clear`` of one of its tops.
    With probability ``hold_prob`` the gripper starts holding a top block.
    """
    if n_objects < 2:
        raise ValueError(f"need at least 2 objects, got {n_objects}")
    objects = tuple(f"o{i}" for i in range(n_objects))
    while True:
        stacks = random_stacks(rng, list(objects), p_new=0.5)
        holding = None
        if rng.random() < hold_prob:
            stack = rng.choice(stacks)
            holding = stack.pop()
            stacks = [s for s in stacks if s]
        state = scene_state(objects, stacks)

        target = random_stacks(rng, list(objects), p_new=0.3)
        ons: list[GroundAtom] = []
        for stack in target:
            ons.extend(On(h, lo) for lo, h in zip(stack, stack[1:], strict=False))
            if rng.random() < table_prob:
                ons.append(On(stack[0], TABLE))
        if not ons:
            continue
        goal = rng.sample(ons, min(rng.randint(*goal_size), len(ons)))
        if rng.random() < clear_prob:
            goal.append(Clear(rng.choice(target)[-1]))
        if not _holds(state, holding, goal):
            return RandomProblem(state, tuple(sorted(set(goal))), holding)


def conflicting_goal(rng: random.Random, objects: tuple[str, ...]) -> tuple[GroundAtom, ...]:
    """A goal no plan can reach: a cycle, a block on two supports, two blocks on one,
    or a block that must be clear while another stands on it."""
    a, b, c = rng.sample(objects, 3)
    kind = rng.randrange(4)
    if kind == 0:
        return (On(a, b), On(b, a)) if rng.random() < 0.5 else (On(a, b), On(b, c), On(c, a))
    if kind == 1:
        return (On(a, b), On(a, c))
    if kind == 2:
        return (On(a, c), On(b, c))
    return (On(a, b), Clear(b))


def _holds(state: SymbolicState, holding: str | None, goal: list[GroundAtom]) -> bool:
    """Whether ``goal`` holds in the stacking model (a held block is not clear)."""
    supported = {a.args[0] for a in state.of(Relation.ON)}
    for atom in goal:
        if atom.args[0] == holding:
            return False
        if atom.relation is Relation.CLEAR:
            if atom not in state:
                return False
        elif atom.args[1] == TABLE:
            if atom.args[0] in supported:
                return False
        elif atom not in state:
            return False
    return True
