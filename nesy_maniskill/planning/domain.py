"""The stacking PDDL domain, read with the ``pddl`` package into plain schemas.

The domain is a user-editable file (``policies/stacking.pddl``), so the planner never
hard-codes its operators: it parses the file once, checks that it stays inside the
fragment our grounder handles (typed STRIPS: conjunctive positive preconditions,
add/delete effects), and hands frozen :class:`ActionSchema` objects to the grounder.
The mapping between PDDL action names and :class:`SymbolicAction` lives here too,
because it is the one place that knows both vocabularies.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction

Fact = tuple[str, ...]
"""A ground PDDL atom as ``(predicate, arg, ...)``, e.g. ``("on", "o1", "table")``."""

DEFAULT_DOMAIN_PATH = Path(__file__).resolve().parents[2] / "policies" / "stacking.pddl"

BLOCK_TYPE = "block"
"""The PDDL type of every scene object in generated problems."""

NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")

# PDDL action name -> how its arguments become a SymbolicAction. ``pick`` carries the
# support it lifts from as a planning-only parameter; the symbolic action omits it.
_TO_SYMBOLIC = {
    "pick": lambda args: SymbolicAction(ActionKind.PICK, (args[0],)),
    "place": lambda args: SymbolicAction(ActionKind.PLACE, (args[0], args[1])),
    "place-on-table": lambda args: SymbolicAction(ActionKind.PLACE, (args[0], TABLE)),
    "look_closer": lambda args: SymbolicAction(ActionKind.LOOK_CLOSER, (args[0],)),
    "push_obstacle": lambda args: SymbolicAction(ActionKind.PUSH_OBSTACLE, (args[0], args[1])),
}


@dataclass(frozen=True)
class ActionSchema:
    """A lifted STRIPS action; arguments of literals are ``?var`` names or constants."""

    name: str
    params: tuple[tuple[str, str], ...]  # (?var, type)
    pre: tuple[Fact, ...]
    add: tuple[Fact, ...]
    delete: tuple[Fact, ...]


@dataclass(frozen=True, eq=False)
class DomainSchema:
    """A parsed domain; compared and hashed by identity (one object per file version)."""

    name: str
    types: Mapping[str, str | None]  # type -> parent type (None for the root)
    constants: Mapping[str, str]  # constant -> type
    predicates: Mapping[str, int]  # predicate -> arity
    actions: tuple[ActionSchema, ...]

    def is_subtype(self, sub: str, sup: str) -> bool:
        t: str | None = sub
        while t is not None:
            if t == sup:
                return True
            t = self.types.get(t)
        return sup == "object"

    @property
    def static_predicates(self) -> frozenset[str]:
        """Predicates no action changes: their truth is fixed by the initial state."""
        changed = {f[0] for a in self.actions for f in a.add + a.delete}
        return frozenset(p for p in self.predicates if p not in changed)


def to_symbolic(action_name: str, args: tuple[str, ...]) -> SymbolicAction:
    """The :class:`SymbolicAction` a grounded PDDL action stands for."""
    try:
        return _TO_SYMBOLIC[action_name](args)
    except KeyError:
        raise ValueError(
            f"PDDL action {action_name!r} has no symbolic counterpart; known: {sorted(_TO_SYMBOLIC)}"
        ) from None


def check_name(name: str) -> None:
    """Object names must be PDDL names and must not shadow the table constant."""
    if not NAME_RE.match(name):
        raise ValueError(
            f"object name {name!r} is not a PDDL name (a letter, then letters, digits, '-' or '_')"
        )
    if name.lower() == TABLE:
        raise ValueError(f"{TABLE!r} is the table constant and cannot name an object")


def load_domain(path: str | Path | None = None) -> DomainSchema:
    """Parse a domain file (default ``policies/stacking.pddl``); cached per file version."""
    p = Path(path) if path is not None else DEFAULT_DOMAIN_PATH
    if not p.is_file():
        raise FileNotFoundError(f"PDDL domain file {p} does not exist")
    return _load_domain(p.resolve(), p.stat().st_mtime_ns)


@functools.lru_cache(maxsize=8)
def _load_domain(path: Path, mtime_ns: int) -> DomainSchema:
    import pddl  # parsing is a one-off per file; keep the import off the planning path
    from pddl.logic.base import And, Not
    from pddl.logic.predicates import Predicate
    from pddl.logic.terms import Variable

    dom = pddl.parse_domain(str(path))

    def term(t) -> str:
        return f"?{t.name}" if isinstance(t, Variable) else str(t.name)

    def atom(p, where: str) -> Fact:
        if not isinstance(p, Predicate):
            raise ValueError(f"{path}: {where} uses {p!r}; only positive atoms are supported")
        return (str(p.name), *(term(t) for t in p.terms))

    def conjuncts(formula) -> tuple:
        if formula is None:
            return ()
        return tuple(formula.operands) if isinstance(formula, And) else (formula,)

    actions = []
    for a in sorted(dom.actions, key=lambda a: a.name):
        params = []
        for v in a.parameters:
            tags = sorted(v.type_tags) or ["object"]
            if len(tags) != 1:
                raise ValueError(f"{path}: action {a.name} parameter ?{v.name} has types {tags}; "
                                 "'either' types are not supported")
            params.append((f"?{v.name}", tags[0]))
        pre = tuple(atom(p, f"the precondition of {a.name}") for p in conjuncts(a.precondition))
        add, delete = [], []
        for e in conjuncts(a.effect):
            if isinstance(e, Not):
                delete.append(atom(e.argument, f"the effect of {a.name}"))
            else:
                add.append(atom(e, f"the effect of {a.name}"))
        actions.append(ActionSchema(str(a.name), tuple(params), pre, tuple(add), tuple(delete)))

    types: dict[str, str | None] = {str(k): (str(v) if v else None) for k, v in dom.types.items()}
    constants = {str(c.name): str(c.type_tag or "object") for c in dom.constants}
    predicates = {str(p.name): p.arity for p in dom.predicates}
    return DomainSchema(str(dom.name), types, constants, predicates, tuple(actions))


def from_symbolic(action: SymbolicAction, facts: frozenset[Fact]) -> tuple[str, tuple[str, ...]]:
    """The grounded PDDL action (name, args) that executes ``action`` in state ``facts``.

    ``pick(x)`` needs the state to name the support x is lifted from; a held or unknown x
    has none, which is reported as a ``ValueError``.
    """
    a = action.args
    if action.kind is ActionKind.PICK:
        support = next((f[2] for f in facts if f[0] == "on" and f[1] == a[0]), None)
        if support is None:
            raise ValueError(f"{action}: {a[0]!r} stands on nothing in this state")
        return "pick", (a[0], support)
    if action.kind is ActionKind.PLACE:
        return ("place-on-table", (a[0],)) if a[1] == TABLE else ("place", a)
    return action.kind.value, a
