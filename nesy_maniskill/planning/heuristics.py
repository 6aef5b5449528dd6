"""Admissible heuristics for :class:`~nesy_maniskill.planning.task.Task` states.

``BlocksLowerBound`` is the default: a stacking-specific count that is cheap (a few
bit tests per goal atom) and tight on the project's goals. ``HMax`` is the generic
fallback for edited domains whose semantics the blocks bound does not know; it is
admissible for any STRIPS task but far weaker and slower.
"""

from __future__ import annotations

import math

from nesy_maniskill.planning.task import Task


class BlocksLowerBound:
    """A lower bound on the number of actions, from the picks every plan must make.

    **Blocks that must be picked.** Let ``M`` hold the blocks (not held) that every plan
    must pick at least once:

    (a) x with a goal ``on(x, y)`` that does not hold now;
    (b) the block standing on y, for a goal ``clear(y)``;
    (c) the block w != x standing on y, for a goal ``on(x, y)`` (y must become clear);
    (d) every block standing above a block of ``M`` (it must be cleared to be picked).

    These hold in every state reachable from a consistent one: ``on(x, y)`` is added
    only by placing x, which needs ``holding(x)``, which only picking x adds; and
    ``clear(y)`` first becomes true by picking the one block standing on y.

    **Blocks that must be picked twice** (``D``). x in ``M`` with goal ``on(x, y1)``,
    where ``y1, y2, ...`` follow the goal's ``on`` chain below x, is picked at least
    twice if x stands above some ``yk`` now, ``y1..y(k-1)`` are in ``M``, and either
    k >= 2, or y1 is in ``M``, or a block lies between x and y1. Each case forces
    another block's pick between x's first pick (x must leave the tower first) and
    x's final placement (everything below x in the goal must be in place first):
    ``y(k-1)``'s final placement onto the cleared ``yk``, y1's own pick, or the pick
    of the block between. The hand holds one block, so x is put down in between and
    picked again. A held block x with goal ``on(x, y)`` also counts when y is in ``M``
    or not clear: x must be put down elsewhere first.

    **Counting.** Picks need an empty hand, so every pick but possibly the last is
    followed by a place, and a held block is placed before the first pick. The plan
    may end holding its last picked block z only if no goal atom mentions z (holding
    z falsifies ``on(z, .)``, ``clear(z)``, ``on(., z)``) and z is picked once, which
    rules out z above a block of ``M`` or z in ``M`` by rule (c) (both need z gone
    before later actions). With ``H`` = 1 if the hand is busy and ``S`` = 1 if some
    block of ``M`` could be that z, a plan has at least ``2(|M| + |D|) + H - S`` pick
    and place actions when ``M`` is not empty, and 1 (a place) when it is empty but
    the held block is mentioned by the goal. Each unmet ``(known x)`` goal needs its
    own information action, which neither picks nor places, so their count adds on.
    The bound never exceeds the true cost: the heuristic is admissible, and A* with
    it returns optimal plans. On the project's goals it is usually exact, so A*
    expands little more than the plan itself.

    Facts the relevance analysis dropped read as false; every rule only reads facts
    that an unmet goal makes relevant, and missing facts only shrink ``M`` and ``D``.
    """

    def __init__(self, task: Task, blocks: tuple[str, ...]) -> None:
        idx = task.index

        def bit(f: tuple[str, ...]) -> int:
            return 1 << idx[f] if f in idx else 0

        bid = {x: 1 << i for i, x in enumerate(blocks)}
        # Indexed by an on-fact's bit_length: the block on top, the block below (0: table).
        self._top = top = [0] * (len(task.facts) + 1)
        self._sup = sup = [0] * (len(task.facts) + 1)
        onto = dict.fromkeys(blocks, 0)  # y -> mask of the facts on(w, y)
        on_from = dict.fromkeys(blocks, 0)  # x -> mask of the facts on(x, y)
        for f, i in idx.items():
            if f[0] == "on" and f[1] in bid:
                top[i + 1] = bid[f[1]]
                sup[i + 1] = bid.get(f[2], 0)
                on_from[f[1]] |= 1 << i
                if f[2] in onto:
                    onto[f[2]] |= 1 << i
        # Indexed by a block bit's bit_length.
        self._onto = [0] * (len(blocks) + 1)
        self._on_from = [0] * (len(blocks) + 1)
        for x, b in bid.items():
            self._onto[b.bit_length()] = onto[x]
            self._on_from[b.bit_length()] = on_from[x]
        self._busy = 0
        for x in blocks:
            self._busy |= bit(("holding", x))

        goal = task.facts_of(task.goal)
        support = {f[1]: f[2] for f in goal if f[0] == "on"}
        on_goals, clear_goals, mentioned = [], [], set()
        self._known_goals = 0
        for f in sorted(goal):
            if f[0] == "on" and f[1] in bid:
                x, y = f[1], f[2]
                mentioned.update((x, y))
                g, hold = bit(f), bit(("holding", x))
                chain, c = [], y
                while c in bid and bid[c] not in chain:
                    chain.append(bid[c])
                    c = support.get(c)
                on_goals.append((g | hold, hold, bid[x], onto.get(y, 0) & ~g, on_from[x],
                                 bid.get(y, 0), onto.get(y, 0), tuple(chain)))
            elif f[0] == "clear":
                mentioned.add(f[1])
                if onto.get(f[1]):
                    clear_goals.append(onto[f[1]])
            elif f[0] == "known":
                self._known_goals |= bit(f)
            else:
                raise ValueError(
                    f"BlocksLowerBound understands on/clear/known goals only, not {f}; "
                    "use the 'hmax' heuristic for other domains"
                )
        self._on_goals = tuple(on_goals)
        self._clear_goals = tuple(clear_goals)
        self._free = sum(b for x, b in bid.items() if x not in mentioned)
        self._mentioned_held = 0
        for x in mentioned & bid.keys():
            self._mentioned_held |= bit(("holding", x))

    def __call__(self, s: int) -> int:
        top, sup, on_from = self._top, self._sup, self._on_from
        m = mc = 0
        for unmet, _, xb, other, _, _, _, _ in self._on_goals:
            if not s & unmet:
                m |= xb
            w = s & other
            if w:
                mc |= top[w.bit_length()]
        mb = 0
        for onto in self._clear_goals:
            w = s & onto
            if w:
                mb |= top[w.bit_length()]
        m |= mb | mc
        if not m:
            return (1 if s & self._mentioned_held else 0) + (self._known_goals & ~s).bit_count()

        onto_of = self._onto
        todo = m
        while todo:  # rule (d): close M upwards
            low = todo & -todo
            todo ^= low
            w = s & onto_of[low.bit_length()]
            if w:
                wb = top[w.bit_length()]
                if not m & wb:
                    m |= wb
                    todo |= wb

        twice = 0
        for _, hold, xb, _, from_x, yb, onto_y, chain in self._on_goals:
            if m & xb:
                if not chain:
                    continue
                w = s & from_x
                direct = below = sup[w.bit_length()]
                anc = 0
                while below:  # anc: every block under x
                    anc |= below
                    below = sup[(s & on_from[below.bit_length()]).bit_length()]
                if anc:
                    for k, y in enumerate(chain):
                        if anc & y and (k or m & y or direct != y):
                            twice += 1
                            break
                        if not m & y:
                            break
            elif s & hold and yb and (m & yb or s & onto_y):
                twice += 1

        last_held = 0  # S: can the plan end holding a block of M it picked once?
        z_all = mb & ~mc & self._free
        while z_all and not last_held:
            z = z_all & -z_all
            z_all ^= z
            below = sup[(s & on_from[z.bit_length()]).bit_length()]
            while below and not m & below:
                below = sup[(s & on_from[below.bit_length()]).bit_length()]
            last_held = 0 if below else 1
        h = 2 * (m.bit_count() + twice) - last_held + (1 if s & self._busy else 0)
        return h + (self._known_goals & ~s).bit_count()


class HMax:
    """h_max (Bonet & Geffner): the costliest goal fact under delete relaxation.

    Admissible for any STRIPS task: reaching a conjunction costs at least as much as
    reaching its costliest member, and ignoring deletes never makes anything costlier.
    Returns ``math.inf`` where even the relaxation cannot reach the goal (a dead end).
    """

    def __init__(self, task: Task) -> None:
        self._ops = [(_indices(op.pre), _indices(op.add)) for op in task.operators]
        self._goal = _indices(task.goal)
        self._n = len(task.facts)

    def __call__(self, s: int) -> float:
        cost = [math.inf] * self._n
        for i in _indices(s):
            cost[i] = 0
        changed = True
        while changed:
            changed = False
            for pre, add in self._ops:
                c = 1 + max((cost[p] for p in pre), default=0)
                if c == math.inf:
                    continue
                for a in add:
                    if c < cost[a]:
                        cost[a] = c
                        changed = True
        return max((cost[g] for g in self._goal), default=0)


def _indices(x: int) -> list[int]:
    return [i for i in range(x.bit_length()) if x >> i & 1]
