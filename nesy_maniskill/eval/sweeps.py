"""A run's sweep axes: the numeric policy settings it varies among otherwise identical entries.

A protocol sweeps a setting by listing one registered policy several times (distinct
labels) at different values of it, its other settings identical (``eval/tuning_nesy.yaml``
and ``eval/theory.yaml`` sweep ``tau_plan``, ``eval/tuning_pomcp.yaml``
``exploration_const``). Nothing names the axis: it is read off the stored protocol, so the
report's sweep figure and the theory's sweep fit (:mod:`~nesy_maniskill.eval.theory`)
follow whatever setting a protocol varies. Entries of the same policy at one value with
other settings (memory-less, fewer retries) form groups of their own, so they do not
become points of the sweep.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.settings import thaw_settings


@dataclass(frozen=True)
class SweepGroup:
    """Entries of one policy identical apart from ``setting``."""

    policy: str  # the registered policy
    setting: str  # the swept setting
    values: Mapping[str, float]  # label -> the setting's value
    settings: Mapping[str, Any]  # the group's other settings
    name: str  # the policy's name with the settings that tell its groups apart

    def distinct(self) -> int:
        return len(set(self.values.values()))


def _numeric(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def sweep_groups(protocol: Protocol | None, setting: str) -> list[SweepGroup]:
    """The protocol's entries that set ``setting`` to a number, grouped by policy and other
    settings (a group of one value is no sweep, but is still a group: it names the others)."""
    groups: dict[tuple[str, str], tuple[dict[str, Any], dict[str, float]]] = {}
    for entry in protocol.policies if protocol else ():
        settings = thaw_settings(entry.settings)
        value = settings.pop(setting, None)
        if not _numeric(value):
            continue
        key = (entry.name, json.dumps(settings, sort_keys=True, default=str))
        groups.setdefault(key, (settings, {}))[1][entry.label] = float(value)
    out = []
    for (policy, _), (settings, values) in groups.items():
        kin = [other for (name, _), (other, _) in groups.items() if name == policy]
        differ = sorted(k for k in set().union(*kin) if len({json.dumps(s.get(k), default=str) for s in kin}) > 1)
        told = ", ".join(f"{k}={settings[k]}" if k in settings else f"{k} unset" for k in differ)
        out.append(SweepGroup(policy, setting, values, settings, f"{policy} ({told})" if told else policy))
    return out


def sweep_axis(protocol: Protocol | None, min_values: int) -> tuple[str, list[SweepGroup]] | None:
    """The run's sweep: of the numeric settings the protocol varies among otherwise identical
    entries (groups of >= ``min_values`` distinct values), the one whose groups hold the most
    entries, the first in the protocol's order among equals; with those groups. None: no
    setting varies so."""
    names = dict.fromkeys(k for e in (protocol.policies if protocol else ()) for k, v in e.settings if _numeric(v))
    found = []
    for setting in names:
        groups = [g for g in sweep_groups(protocol, setting) if g.distinct() >= min_values]
        if groups:
            found.append((setting, groups))
    return max(found, key=lambda f: sum(len(g.values) for g in f[1]), default=None)
