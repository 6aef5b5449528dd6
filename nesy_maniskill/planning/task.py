"""Grounded STRIPS tasks over bitsets, and the grounder that builds them.

A state is a Python ``int`` whose bit ``i`` says whether fact ``i`` holds; an operator's
precondition, add and delete lists are ints too. Applicability is ``s & pre == pre``
and application ``(s & ~delete) | add``: a few machine words per test, where sets of
strings (pyperplan's representation) cost a hash per fact. Ints are also immutable and
hash fast, so they serve directly as keys of the search's closed list.

Grounding is split in two. Instantiating every action schema over the objects depends
on the domain and the object names only, which stay fixed during an episode, so it is
cached. Per problem we then (1) drop operators whose static preconditions (predicates
no action changes) are false initially and strip the true ones, and (2) keep only
operators relevant to the goal, found backwards like pyperplan's relevance analysis:
goal facts are relevant, and so are the preconditions of every operator that adds a
relevant fact. Unlike pyperplan, an operator that only *deletes* relevant facts is
dropped as well: without negative preconditions deleting a fact never enables
anything, so removing such an operator from any plan leaves a valid, shorter plan.
Irrelevant facts are masked out of states and effects, so states that differ only in
them are one search node. This is what prunes ``look_closer``/``push_obstacle``
whenever no ``(known x)`` goal asks for them.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from nesy_maniskill.planning.domain import BLOCK_TYPE, DomainSchema, Fact
from nesy_maniskill.planning.problem import Problem


@dataclass(frozen=True)
class Operator:
    """A grounded action: PDDL action name, arguments and bitset lists."""

    name: str
    args: tuple[str, ...]
    pre: int
    add: int
    delete: int

    def __str__(self) -> str:
        return f"({' '.join((self.name, *self.args))})"

    __repr__ = __str__


@dataclass(frozen=True)
class _RawOp:
    name: str
    args: tuple[str, ...]
    pre: int  # fluent preconditions
    static: int  # static preconditions, checked against the initial state
    add: int
    delete: int
    key: int  # bit of the precondition the successor generator indexes this operator by


@dataclass(frozen=True)
class _Grounding:
    facts: tuple[Fact, ...]
    index: dict[Fact, int]
    ops: tuple[_RawOp, ...]


class Task:
    """A grounded STRIPS task with a precomputed successor generator; built by :func:`ground`.

    The generator files every operator under one of its preconditions (the one the
    fewest operators share) in a table indexed by ``bit.bit_length()``. Successors of
    ``s`` are then found by visiting only the set bits of ``s & key_mask`` and testing
    the few operators filed there, instead of all operators: in the stacking domain
    about one test per block per state.
    """

    def __init__(
        self,
        facts: tuple[Fact, ...],
        index: dict[Fact, int],
        init: int,
        goal: int,
        operators: tuple[Operator, ...],
        generator: _Generator,
    ) -> None:
        self.facts = facts
        self.index = index  # fact -> bit position
        self.init = init
        self.goal = goal
        self.operators = operators
        #: ``table[bit.bit_length()]``: (pre, keep-mask, add, operator) filed under that bit.
        self.table = generator.table
        self.key_mask = generator.key_mask
        #: operators without preconditions, applicable everywhere.
        self.unkeyed = generator.unkeyed

    def facts_of(self, state: int) -> frozenset[Fact]:
        return frozenset(f for i, f in enumerate(self.facts) if state >> i & 1)

    def goal_reached(self, state: int) -> bool:
        return state & self.goal == self.goal

    def successors(self, state: int) -> Iterator[tuple[Operator, int]]:
        """``(operator, next state)`` for every operator applicable in ``state``."""
        x = state & self.key_mask
        table = self.table
        while x:
            low = x & -x
            x ^= low
            for pre, keep, add, op in table[low.bit_length()]:
                if state & pre == pre:
                    yield op, (state & keep) | add
        for pre, keep, add, op in self.unkeyed:
            if state & pre == pre:
                yield op, (state & keep) | add


_Entry = tuple[int, int, int, Operator]


@dataclass(frozen=True)
class _Generator:
    table: tuple[tuple[_Entry, ...], ...]
    key_mask: int
    unkeyed: tuple[_Entry, ...]

    @classmethod
    def build(
        cls, n_facts: int, operators: tuple[Operator, ...], keys: tuple[int, ...]
    ) -> _Generator:
        table: list[list[_Entry]] = [[] for _ in range(n_facts + 1)]
        unkeyed: list[_Entry] = []
        key_mask = 0
        for op, key in zip(operators, keys, strict=True):
            entry = (op.pre, ~op.delete, op.add, op)
            if key:
                table[key.bit_length()].append(entry)
                key_mask |= key
            else:
                unkeyed.append(entry)
        return cls(tuple(tuple(t) for t in table), key_mask, tuple(unkeyed))


@dataclass(frozen=True, eq=False)
class _Grounding:
    """Every instantiation of every schema over one object list (hashed by identity)."""

    facts: tuple[Fact, ...]
    index: dict[Fact, int]
    ops: tuple[Operator, ...]  # fluent preconditions only
    static: tuple[int, ...]  # per operator: its static preconditions
    keys: tuple[int, ...]  # per operator: the precondition bit it is filed under
    adders: tuple[tuple[int, ...], ...]  # per fact: the operators adding it
    static_mask: int  # every static fact


def without(task: Task, dropped: Callable[[Operator], bool]) -> Task:
    """``task`` without the operators ``dropped`` selects (e.g. those standing for actions
    the skills refused on the present estimates). Removing operators only lengthens or
    removes plans, so every admissible heuristic of ``task`` stays admissible."""
    def keep(entries: tuple[_Entry, ...]) -> tuple[_Entry, ...]:
        return tuple(e for e in entries if not dropped(e[3]))

    generator = _Generator(tuple(keep(t) for t in task.table), task.key_mask, keep(task.unkeyed))
    operators = tuple(op for op in task.operators if not dropped(op))
    return Task(task.facts, task.index, task.init, task.goal, operators, generator)


def ground(domain: DomainSchema, problem: Problem, *, relevance: bool = True) -> Task:
    """Ground ``problem`` in ``domain``: static pruning, then (optionally) relevance pruning.

    Everything but the initial and goal bitsets is memoised on what it depends on
    (objects; static facts true initially; goal), so replanning towards one goal during
    an episode re-grounds nothing, and new goals usually reuse the successor generator.
    """
    g = _ground_schemas(domain, problem.objects)
    facts, index = g.facts, g.index
    missing = sorted(f for f in problem.goal if f not in index)
    if missing:  # goal facts no operator mentions: fixed forever, they still need a bit
        facts = facts + tuple(missing)
        index = {f: i for i, f in enumerate(facts)}
    init = goal = 0
    for f in problem.init:
        i = index.get(f)
        if i is not None:
            init |= 1 << i
    for f in problem.goal:
        goal |= 1 << index[f]
    static_key = init & g.static_mask
    relevant, kept = (_relevance if relevance else _no_relevance)(g, static_key, goal)
    operators, gen = _pruned(g, kept, relevant)
    return Task(facts, index, init & relevant, goal, operators, gen)


def _relevance(g: _Grounding, static_key: int, goal: int) -> tuple[int, int]:
    """Relevant facts and operators (as a bitset over operator indices) for ``goal``.

    The relevant set of a conjunction is the union of its facts' relevant sets (the
    closure distributes over union), so the closure is memoised per goal fact: new
    goals over facts seen before cost a few ORs.
    """
    relevant = goal
    used = 0
    for i in _indices(goal):
        r, u = _fact_relevance(g, static_key, i)
        relevant |= r
        used |= u
    return relevant, used


@functools.lru_cache(maxsize=4096)
def _fact_relevance(g: _Grounding, static_key: int, fact: int) -> tuple[int, int]:
    """The relevance closure of one fact, by a worklist (each operator visited once)."""
    ops, static, adders = g.ops, g.static, g.adders
    relevant = 1 << fact
    todo = [fact] if fact < len(adders) else []
    used = 0
    while todo:
        for k in adders[todo.pop()]:
            if used >> k & 1 or static[k] & ~static_key:
                continue
            used |= 1 << k
            new = ops[k].pre & ~relevant
            if new:
                relevant |= new
                todo.extend(_indices(new))
    return relevant, used


@functools.lru_cache(maxsize=64)
def _no_relevance(g: _Grounding, static_key: int, goal: int) -> tuple[int, int]:
    kept = 0
    for k, st in enumerate(g.static):
        if not st & ~static_key:
            kept |= 1 << k
    return ((1 << len(g.facts)) - 1) & ~g.static_mask | goal, kept


@functools.lru_cache(maxsize=64)
def _pruned(
    g: _Grounding, kept: int, relevant: int
) -> tuple[tuple[Operator, ...], _Generator]:
    operators = tuple(
        Operator(op.name, op.args, op.pre, op.add & relevant, op.delete & relevant)
        for op in (g.ops[k] for k in _indices(kept))
    )
    keys = tuple(g.keys[k] for k in _indices(kept))
    return operators, _Generator.build(len(g.facts), operators, keys)


@functools.lru_cache(maxsize=32)
def _ground_schemas(domain: DomainSchema, objects: tuple[str, ...]) -> _Grounding:
    """Every instantiation of every schema over ``objects`` (typed ``block``) and constants."""
    typed = {o: BLOCK_TYPE for o in objects}
    typed.update(domain.constants)
    statics = domain.static_predicates
    index: dict[Fact, int] = {}

    def mask(facts: Iterable[Fact]) -> int:
        m = 0
        for f in facts:
            m |= 1 << index.setdefault(f, len(index))
        return m

    ops: list[Operator] = []
    static: list[int] = []
    static_mask = 0
    for schema in domain.actions:
        candidates = [
            [o for o, t in typed.items() if domain.is_subtype(t, ptype)]
            for _, ptype in schema.params
        ]
        names = [v for v, _ in schema.params]
        for args in itertools.product(*candidates):
            binding = dict(zip(names, args, strict=True))

            def sub(lits: tuple[Fact, ...], binding=binding) -> list[Fact]:
                return [(f[0], *(binding.get(a, a) for a in f[1:])) for f in lits]

            pre_f = sub(schema.pre)
            fluent = mask(f for f in pre_f if f[0] not in statics)
            st = mask(f for f in pre_f if f[0] in statics)
            add = mask(sub(schema.add))
            delete = mask(sub(schema.delete)) & ~add  # STRIPS: add wins over delete
            add &= ~fluent  # adding a fact the precondition requires changes nothing
            ops.append(Operator(schema.name, tuple(args), fluent, add, delete))
            static.append(st)
            static_mask |= st

    sharing: dict[int, int] = {}
    for op in ops:
        for b in _bits(op.pre):
            sharing[b] = sharing.get(b, 0) + 1
    keys = tuple(min(_bits(op.pre), key=lambda b: (sharing[b], b), default=0) for op in ops)
    facts = tuple(sorted(index, key=index.__getitem__))
    adders: list[list[int]] = [[] for _ in facts]
    for k, op in enumerate(ops):
        for b in _bits(op.add):
            adders[b.bit_length() - 1].append(k)
    return _Grounding(
        facts, dict(index), tuple(ops), tuple(static), keys,
        tuple(tuple(a) for a in adders), static_mask,
    )


def _indices(x: int) -> list[int]:
    out = []
    while x:
        low = x & -x
        out.append(low.bit_length() - 1)
        x ^= low
    return out


def _bits(x: int) -> list[int]:
    out = []
    while x:
        low = x & -x
        out.append(low)
        x ^= low
    return out
