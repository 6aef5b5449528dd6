"""The driver loop over long-lived Ray actors, shared by evaluation and data generation.

Each actor is a process that builds its worlds once and keeps them between items (an
episode, a shard), like a process-pool worker. The driver gives every idle actor the
next item as soon as it finishes one (``ray.wait``: dynamic scheduling, no static
chunks), hands each result to ``on_result`` in the driver (which alone writes the
store), and replaces actors:

* every ``recycle_every`` items, gracefully (its worlds closed, then the process
  exits): ManiSkill #902, Vulkan resources leak over long multi-process RGB runs;
* when one dies mid-item (``ray.kill``, the OOM killer, a segfault:
  ``RayActorError``), at once: the item is retried on the fresh actor, and if that
  one dies too it goes to ``on_failure`` with the reason; the run goes on.

An exception raised inside an actor method is a bug of that item, not of the actor:
it goes to ``on_failure`` without a retry. Ctrl-C (or any exception in the driver)
kills every actor on the way out; what ``on_result`` stored stays stored.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

from nesy_maniskill.jobs.ray.cluster import import_ray

T = TypeVar("T")
ATTEMPTS = 2
"""Tries an item gets when its actor dies: the first, and one on a fresh actor."""


class WorkQueue(Protocol[T]):
    """Pending items; ``take(group)`` prefers items of the group an actor already holds."""

    def take(self, current: Any) -> T | None: ...

    def __bool__(self) -> bool: ...


class Fifo(Generic[T]):
    """Items in order, no groups (shards: every actor holds the same env)."""

    def __init__(self, items: Iterable[T]) -> None:
        self.items = deque(items)

    def take(self, current: Any) -> T | None:
        return self.items.popleft() if self.items else None

    def __bool__(self) -> bool:
        return bool(self.items)


@dataclass
class _Slot:
    """One actor's place in the loop, and what it runs now."""

    actor: Any
    item: Any = None
    attempt: int = 0
    ref: Any = None  # the ObjectRef of the running item
    done: int = 0  # items this actor finished
    group: Hashable | None = None


def reason_of(error: BaseException) -> str:
    """The first line of a Ray error: why the actor or the task failed."""
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}".rstrip(": ")


def run_on_actors(
    queue: WorkQueue[T],
    spawn: Callable[[], Any],
    submit: Callable[[Any, T], Any],
    on_result: Callable[[T, Any], None],
    on_failure: Callable[[T, str, bool], None],
    actors: int,
    recycle_every: int | None = None,
    group_of: Callable[[T], Hashable] = lambda item: None,
    on_dispatch: Callable[[T, int, Any], None] | None = None,
) -> None:
    """Run every item of ``queue`` on ``actors`` actors (see the module docstring).

    ``spawn()`` starts an actor (it must have a ``close`` method); ``submit(actor, item)``
    calls it and returns the ObjectRef. ``on_failure(item, reason, died)`` gets items
    that failed for good (``died``: the actor died on every attempt). ``on_dispatch(item,
    attempt, actor)`` is called after each submission (a hook for fault-injection tests).
    """
    ray = import_ray()
    slots: list[_Slot] = []

    def dispatch(slot: _Slot, item: T, attempt: int) -> None:
        slot.item, slot.attempt, slot.group = item, attempt, group_of(item)
        slot.ref = submit(slot.actor, item)
        if on_dispatch is not None:
            on_dispatch(item, attempt, slot.actor)

    def feed(slot: _Slot) -> None:
        item = queue.take(slot.group)
        if item is None:
            slot.item = slot.ref = None
            return
        dispatch(slot, item, 1)

    def retire(actor: Any) -> None:
        """Close its worlds, then let the process exit once that is done (no waiting)."""
        actor.close.remote()
        actor.__ray_terminate__.remote()

    try:
        for _ in range(actors):
            if not queue:
                break
            slots.append(slot := _Slot(spawn()))
            feed(slot)
        while running := {s.ref: s for s in slots if s.ref is not None}:
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                slot = running[ref]
                item, attempt = slot.item, slot.attempt
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayActorError as e:  # the process died mid-item
                    ray.kill(slot.actor)
                    slot.actor, slot.done = spawn(), 0
                    if attempt < ATTEMPTS:
                        dispatch(slot, item, attempt + 1)
                        continue
                    on_failure(item, f"actor died on each of {ATTEMPTS} attempts; last: {reason_of(e)}", True)
                    feed(slot)
                    continue
                except ray.exceptions.RayError as e:  # the method raised: the item's bug
                    on_failure(item, reason_of(e), False)
                    feed(slot)
                    continue
                on_result(item, result)
                slot.done += 1
                if recycle_every is not None and slot.done >= recycle_every and queue:
                    retire(slot.actor)
                    slot.actor, slot.done = spawn(), 0
                feed(slot)
        for slot in slots:
            retire(slot.actor)
        slots.clear()
    finally:
        for slot in slots:  # interrupted: no graceful close, the processes just go
            ray.kill(slot.actor)
