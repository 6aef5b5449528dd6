"""From a :class:`SymbolicState` and goal atoms to a stacking problem (facts and PDDL text).

Perception gives the planner a thresholded state: only the atoms it is sure of. The
planner needs a complete blocks-world configuration, so the state is completed under
the closed-world reading the project uses everywhere: an object that is ``On`` nothing
and not held stands on the table, and an object with nothing ``On`` it (and not held)
is clear. ``Clear`` atoms of the state are therefore not copied but checked: one that
contradicts an ``On`` atom is an error, because no plan from a contradictory state
means anything. The same facts feed our grounder directly (no text round trip on the
planning path) and :meth:`Problem.to_pddl`, which other planners can read.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from nesy_maniskill.planning.domain import BLOCK_TYPE, Fact, check_name
from nesy_maniskill.symbolic.actions import TABLE
from nesy_maniskill.symbolic.atoms import GroundAtom, Relation, SymbolicState
from nesy_maniskill.symbolic.stacks import Stacks

# PDDL predicate of each relation; the scene relations are copied into the facts as they are.
_PDDL_NAME = {rel: rel.value.lower() for rel in Relation}
_GOAL_RELATIONS = (Relation.ON, Relation.CLEAR)


@dataclass(frozen=True)
class Problem:
    """A ground stacking problem: blocks, initial facts and goal facts."""

    name: str
    objects: tuple[str, ...]
    init: frozenset[Fact]
    goal: frozenset[Fact]

    def to_pddl(self, domain: str = "stacking") -> str:
        def fmt(f: Fact) -> str:
            return f"({' '.join(f)})"

        init = "\n    ".join(fmt(f) for f in sorted(self.init))
        goal = "".join(" " + fmt(f) for f in sorted(self.goal))
        return (
            f"(define (problem {self.name})\n"
            f"  (:domain {domain})\n"
            f"  (:objects {' '.join(self.objects)} - {BLOCK_TYPE})\n"
            f"  (:init\n    {init})\n"
            f"  (:goal (and{goal})))\n"
        )


def make_problem(
    state: SymbolicState,
    goal: Iterable[GroundAtom],
    holding: str | None = None,
    *,
    known: Iterable[str] = (),
    must_know: Iterable[str] = (),
    name: str = "nesy",
) -> Problem:
    """Complete ``state`` into initial facts and translate ``goal`` into goal facts.

    ``holding`` is the object in the gripper (it appears in no ``On`` atom). ``known``
    lists objects whose relations are already certain; ``must_know`` objects whose
    relations the plan must make certain (adds ``(known x)`` goals, which is what
    makes the information actions relevant). Goals may use ``On`` (second argument an
    object or :data:`TABLE`) and ``Clear`` only.
    """
    objects = tuple(state.objects)
    seen: dict[str, str] = {}
    for o in objects:
        check_name(o)
        if o.lower() in seen:
            raise ValueError(f"object names {seen[o.lower()]!r} and {o!r} clash (PDDL ignores case)")
        seen[o.lower()] = o
    if holding is not None and holding not in objects:
        raise ValueError(f"held object {holding!r} is not one of {objects}")

    stacks: Stacks[str] = Stacks()
    below, above = stacks.below, stacks.above
    clear: list[str] = []
    scene: list[Fact] = []
    for atom in state.atoms:  # one pass, no sorting: this runs on every planning call
        rel = atom.relation
        if rel is Relation.ON:
            x, y = atom.args
            if holding in (x, y):
                raise ValueError(f"state has {atom} but {holding!r} is held")
            if x in below:
                first, second = sorted((below[x], y))
                raise ValueError(f"state puts {x!r} on both {first!r} and {second!r}")
            if y in above:
                first, second = sorted((above[y], x))
                raise ValueError(f"state puts both {first!r} and {second!r} on {y!r}")
            stacks.put(x, y)
        elif rel is Relation.CLEAR:
            clear.append(atom.args[0])
        else:
            scene.append((_PDDL_NAME[rel], *atom.args))
    chain = stacks.cycle()
    if chain is not None:
        raise ValueError(f"state's On atoms form a cycle through {chain}")
    for c in sorted(clear):
        if c in above:
            raise ValueError(f"state has Clear({c}) but also On({above[c]}, {c})")

    init: set[Fact] = {("clear", TABLE)}
    init.add(("holding", holding) if holding is not None else ("handempty",))
    for o in objects:
        if o == holding:
            continue
        init.add(("on", o, below.get(o, TABLE)))
        if o not in above:
            init.add(("clear", o))
    init.update(scene)
    init.update(("known", o) for o in _check_objects(known, objects, "known"))

    goal_facts: set[Fact] = set()
    for atom in goal:
        if atom.relation not in _GOAL_RELATIONS:
            raise ValueError(
                f"goal atom {atom}: goals may only use {[r.value for r in _GOAL_RELATIONS]}"
            )
        first, *rest = atom.args
        _check_objects([first], objects, f"goal atom {atom}")
        if rest and rest[0] != TABLE:
            _check_objects(rest, objects, f"goal atom {atom}")
        goal_facts.add((_PDDL_NAME[atom.relation], *atom.args))
    goal_facts.update(("known", o) for o in _check_objects(must_know, objects, "must_know"))
    return Problem(name, objects, frozenset(init), frozenset(goal_facts))


def goal_conflict(problem: Problem) -> str | None:
    """Why the goal can never hold in the stacking domain, or ``None`` if it can.

    From a consistent state every reachable state is a forest of stacks on the table:
    each block stands on one support, carries at most one block, is not clear while
    something stands on it, and ``on`` has no cycles. Goals that break one of these
    invariants are unsolvable, and saying so up front spares an exhaustive search.
    Goals that respect them are always solvable (unstack everything, build the chains).
    """
    stacks: Stacks[str] = Stacks()
    below, above = stacks.below, stacks.above
    for f in sorted(problem.goal):
        if f[0] != "on":
            continue
        x, y = f[1], f[2]
        if x in below:
            return f"goal puts {x} on both {below[x]} and {y}"
        if y in above:  # the table is never in it: it carries any number
            return f"goal puts both {above[y]} and {x} on {y}"
        stacks.put(x, y)
    for f in problem.goal:
        if f[0] == "clear" and f[1] in above:
            return f"goal wants {f[1]} clear and {above[f[1]]} on it"
    chain = stacks.cycle()
    return None if chain is None else f"goal's On atoms form a cycle through {chain}"


def atoms_of(objects: tuple[str, ...], facts: Iterable[Fact]) -> frozenset[GroundAtom]:
    """The facts as project atoms, with the project's definitions (predicates.py).

    ``On`` with the table is implicit (not an atom); ``Clear(x)`` means nothing stands
    on x, so a held block is clear here although the PDDL domain says it is not.
    """
    atoms: set[GroundAtom] = set()
    covered: set[str] = set()
    for f in facts:
        if f[0] == "on":
            if f[2] != TABLE:
                atoms.add(GroundAtom(Relation.ON, (f[1], f[2])))
                covered.add(f[2])
        elif f[0] in ("leftof", "closeto", "touching"):
            atoms.add(GroundAtom(Relation.parse(f[0]), (f[1], f[2])))
    atoms.update(GroundAtom(Relation.CLEAR, (o,)) for o in objects if o not in covered)
    return frozenset(atoms)


def _check_objects(names: Iterable[str], objects: tuple[str, ...], what: str) -> list[str]:
    names = list(names)
    unknown = [n for n in names if n not in objects]
    if unknown:
        raise ValueError(f"{what} names unknown objects {unknown}; objects are {objects}")
    return names
