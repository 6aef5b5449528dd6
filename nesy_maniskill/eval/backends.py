"""Where a run's episodes run: a backend, chosen by name (``--backend pool|ray``).

:func:`~nesy_maniskill.eval.evaluate.evaluate` needs one thing of a backend: run these
jobs with the run's :class:`~nesy_maniskill.eval.pool.RunContext` and hand every row to
``on_row`` the moment it exists (the driver alone writes the store, so a backend never
touches it, and the backend is not part of the config hash: a run resumes on another).
The process pool is built in (``pool``). Other backends register themselves like
policies and translators (:mod:`nesy_maniskill.plugins`): with :func:`register_backend`
where they are defined, and through the entry-point group ``nesy_maniskill.backends``
(this project's own pyproject declares ``ray``, whose code lives in the application
layer, :mod:`nesy_maniskill.jobs.ray`, so that ``eval`` never imports it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

from nesy_maniskill.eval.pool import EpisodeFn, RunContext, run_jobs
from nesy_maniskill.eval.protocol import Job
from nesy_maniskill.eval.store import EpisodeRow
from nesy_maniskill.plugins import Registry

ENTRY_POINT_GROUP = "nesy_maniskill.backends"
DEFAULT_BACKEND = "pool"


class Backend(Protocol):
    """Runs a run's episodes and hands back their rows."""

    def check(self) -> None:
        """Raise a :class:`~nesy_maniskill.errors.UserError` if this backend cannot run
        here (Ray not installed): called before the run folder exists."""

    def run(self, jobs: Sequence[Job], on_row: Callable[[EpisodeRow], None], ctx: RunContext,
            workers: int, episode_fn: str | EpisodeFn) -> None:
        """Run ``jobs``, calling ``on_row`` with each finished row (crashed episodes are
        error rows, never exceptions); ``workers`` is the run's ``--workers``."""


_REGISTRY: Registry[Callable[[], Backend]] = Registry("backend", ENTRY_POINT_GROUP, "register_backend")

B = TypeVar("B", bound=Callable[[], Backend])


def register_backend(name: str, replace: bool = False) -> Callable[[B], B]:
    """Decorator of a backend class (or factory) whose no-argument call makes the backend
    with its default settings (``evaluate(..., backend=name)``)."""
    def decorate(factory: B) -> B:
        _REGISTRY.add(name, factory, replace=replace)
        return factory

    return decorate


def make_backend(backend: str | Backend) -> Backend:
    """A backend object as it is, or the registered one of that name with its defaults."""
    return _REGISTRY.get(backend)() if isinstance(backend, str) else backend


@register_backend(DEFAULT_BACKEND)
@dataclass(frozen=True)
class ProcessPool:
    """Worker processes of this machine (:func:`nesy_maniskill.eval.pool.run_jobs`)."""

    def check(self) -> None:
        pass

    def run(self, jobs: Sequence[Job], on_row: Callable[[EpisodeRow], None], ctx: RunContext,
            workers: int, episode_fn: str | EpisodeFn) -> None:
        run_jobs(jobs, on_row, ctx, workers=workers, episode_fn=episode_fn)
