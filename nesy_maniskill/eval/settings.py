"""Settings as an :class:`~nesy_maniskill.eval.episode.EpisodeSpec` holds them, and back.

A spec must be hashable (it keys the results store), so the nested YAML settings of a
policy or translator are frozen into sorted pairs; the runner and the store thaw them
again. This module sits below both :mod:`~nesy_maniskill.eval.episode` and
:mod:`~nesy_maniskill.eval.protocol`, which both need it, so neither imports the other
to convert settings.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


class FrozenMapping(tuple):
    """A nested settings mapping as sorted ``(key, value)`` pairs: hashable, and told apart
    from a list of pairs when a run folder's protocol is written back to YAML."""


def _freeze(value: Any) -> Any:
    """YAML values as hashable ones (lists -> tuples, mappings -> :class:`FrozenMapping`),
    because :class:`EpisodeSpec` must stay hashable to key the results store."""
    if isinstance(value, Mapping):
        return FrozenMapping(sorted((str(k), _freeze(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    """The YAML-safe form of a frozen value (the inverse of :func:`_freeze`)."""
    if isinstance(value, FrozenMapping):
        return {k: _thaw(v) for k, v in value}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def freeze_settings(settings: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    """Settings as :class:`EpisodeSpec` holds them: sorted ``(name, frozen value)`` pairs."""
    return tuple(sorted((k, _freeze(v)) for k, v in settings.items()))


def thaw_settings(settings: tuple[tuple[str, Any], ...]) -> dict[str, Any]:
    """Plain settings (nested mappings as dicts, tuples as lists) from frozen ones."""
    return {k: _thaw(v) for k, v in settings}

