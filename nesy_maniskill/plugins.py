"""Named plug-ins: one registry per kind (policies, translators, sensor models), one way to fill it.

Like ManiSkill's ``@register_env``, a class registers itself under a name where it is
defined (``@register_policy("nesy")``); the built-in modules are imported by the package
``__init__`` (policies) or by the registry before its first use (translators, whose
modules import torch and ManiSkill), so their names exist whenever a name is asked for. A distribution installed
beside this project adds its own by declaring an entry point in the kind's group::

    # the plug-in's pyproject.toml
    [project.entry-points."nesy_maniskill.policies"]
    my-policy = "mypkg.policy:MyPolicy"   # MyPolicy is decorated with @register_policy("my-policy")

The entry point's name is the plug-in's name. It is loaded (its module imported, which
runs the decorator) the first time that name is asked for and is not registered, or
when all names are listed (as a protocol's validation does, so a broken plug-in fails
the run before its first episode, not in every worker). So a protocol can name a policy
from the user's own package without this project knowing about it; a plug-in that cannot
be loaded raises :class:`PluginError` naming the entry point and the package it came from.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Iterator
from importlib.metadata import EntryPoint, entry_points
from typing import Generic, TypeVar

from nesy_maniskill.errors import UserError

NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*")
"""Plug-in names: lower case, digits, ``-`` and ``_`` (``nesy-noinfo``, ``ns-vqa``)."""

T = TypeVar("T")


class PluginError(UserError, RuntimeError):
    """An installed entry point that cannot be loaded or does not register what it names
    (a :class:`UserError`: the command line reports it as one line naming the package)."""


def check_name(kind: str, name: object) -> str:
    """``name`` if it is a valid plug-in name, else a ``ValueError`` saying what is valid."""
    if not isinstance(name, str) or NAME_PATTERN.fullmatch(name) is None:
        raise ValueError(
            f"{kind} names must match {NAME_PATTERN.pattern} (lower case, digits, '-', '_'), "
            f"got {name!r}"
        )
    return name


class Registry(Generic[T]):
    """Names -> entries of one kind, filled by a decorator and by the entry-point ``group``.

    ``decorator`` is the name of the kind's registration decorator, for error messages;
    ``builtins`` the modules that register the built-in entries, imported when the registry
    is first read (not on :meth:`add`: a built-in module's own decorator calls it while that
    module is half imported, and the other built-ins may import it).
    """

    def __init__(self, kind: str, group: str, decorator: str, builtins: tuple[str, ...] = ()) -> None:
        self.kind, self.group, self.decorator = kind, group, decorator
        self._entries: dict[str, T] = {}
        self._loaded: set[tuple[str, str]] = set()  # (name, value) of entry points loaded
        self._builtins = builtins

    def _load_builtins(self) -> None:
        modules, self._builtins = self._builtins, ()  # emptied first: imported once, whatever happens
        for module in modules:
            importlib.import_module(module)

    def add(self, name: str, entry: T, replace: bool = False) -> None:
        """Register ``entry`` as ``name``; a second registration needs ``replace=True``."""
        check_name(self.kind, name)
        if name in self._entries and not replace:
            raise ValueError(f"{self.kind} {name!r} is already registered (pass replace=True)")
        self._entries[name] = entry

    def get(self, name: str) -> T:
        """The entry of ``name``, loading its entry point if it is not registered yet."""
        self._load_builtins()
        if name not in self._entries and isinstance(name, str):
            for ep in self._entry_points(name):
                self._load(ep)
        if name not in self._entries:
            # The choices are named without loading the other entry points, so a typo is
            # reported as a typo even beside a broken plug-in.
            known = set(self._entries) | {ep.name for ep in self._entry_points()}
            raise ValueError(f"unknown {self.kind} {name!r}; valid choices: {sorted(known)}")
        return self._entries[name]

    def names(self) -> list[str]:
        """Every registered name, after loading every entry point of the group."""
        self._load_builtins()
        for ep in self._entry_points():
            self._load(ep)
        return sorted(self._entries)

    def _entry_points(self, name: str | None = None) -> Iterator[EntryPoint]:
        for ep in entry_points(group=self.group):
            if name is None or ep.name == name:
                yield ep

    def _load(self, ep: EntryPoint) -> None:
        if (ep.name, ep.value) in self._loaded:
            return
        package = repr(ep.dist.name) if ep.dist is not None else "unknown"
        where = f"entry point {ep.name} = {ep.value!r} (group {self.group}) of package {package}"
        try:
            ep.load()
        except Exception as e:
            raise PluginError(f"{where} failed to load: {type(e).__name__}: {e}") from e
        if ep.name not in self._entries:
            raise PluginError(
                f"{where} registered no {self.kind} named {ep.name!r}; "
                f"decorate its class with @{self.decorator}({ep.name!r})"
            )
        self._loaded.add((ep.name, ep.value))
