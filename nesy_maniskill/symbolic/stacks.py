"""What stands on what: the support relation of a blocks world, in one place.

``On(x, y)`` atoms say which object stands on which. Planning, the policies and the
skills' oracle all read them as a map ``below`` (x -> what x stands on) and its inverse
``above`` (y -> what stands on y), and walk those maps: down a pile (does it close a
cycle?), up a pile (what is on top?). :class:`Stacks` is that reading. Objects in no
``On`` atom stand on the table; :data:`TABLE` may appear as a support, but never
carries anything in ``above`` (it holds any number of objects). Keys may be names or
indices, whatever the caller numbers its objects by.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Generic, TypeVar

from nesy_maniskill.symbolic.actions import TABLE
from nesy_maniskill.symbolic.atoms import Relation, SymbolicState

T = TypeVar("T", bound=Hashable)


class Stacks(Generic[T]):
    """The supports of a set of objects, read from a state or built one ``put`` at a time."""

    def __init__(self) -> None:
        self.below: dict[T, T] = {}
        self.above: dict[T, T] = {}

    @classmethod
    def of(cls, state: SymbolicState) -> Stacks[str]:
        """The stacks of ``state``'s On atoms as they are, unchecked (the simulator's truth
        may put an object bridging two others on both: the later atom is its support;
        ``above`` is read from ``below``)."""
        stacks: Stacks[str] = cls()
        stacks.below = {a.args[0]: a.args[1] for a in state.of(Relation.ON)}
        stacks.above = {y: x for x, y in stacks.below.items() if y != TABLE}
        return stacks

    def put(self, x: T, y: T) -> None:
        """Record that ``x`` stands on ``y`` (callers check :meth:`reaches` and the maps first)."""
        self.below[x] = y
        if y != TABLE:
            self.above[y] = x

    def reaches(self, start: T, target: T) -> bool:
        """Whether following supports down from ``start`` reaches ``target``: putting
        ``target`` on ``start`` would then close a cycle."""
        seen = set()
        x = start
        while x in self.below and x not in seen:
            seen.add(x)
            x = self.below[x]
            if x == target:
                return True
        return start == target

    def cycle(self) -> list[T] | None:
        """A pile that stands on itself: the objects from the first (in sorted order) whose
        supports lead back into the chain, or ``None`` when the supports form a forest."""
        for x in sorted(self.below):
            chain, y = [x], self.below[x]
            while y in self.below:
                if y in chain:
                    return chain
                chain.append(y)
                y = self.below[y]
        return None

    def top_of(self, x: T) -> T | None:
        """The topmost object of the pile standing on ``x`` (``None`` if nothing is on it)."""
        top = None
        cur = x
        seen = {x}
        while cur in self.above and self.above[cur] not in seen:
            cur = self.above[cur]
            seen.add(cur)
            top = cur
        return top
