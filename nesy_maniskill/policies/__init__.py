"""Named policies: beliefs in, symbolic actions out (see :mod:`nesy_maniskill.policies.base`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from nesy_maniskill.policies.base import Decision, Policy
from nesy_maniskill.policies.nesy import (
    NesyConfig,
    NesyPolicy,
    NoInfoPolicy,
    OraclePolicy,
    ThresholdPolicy,
)

POLICIES: dict[str, type[Policy]] = {
    NesyPolicy.name: NesyPolicy,
    NoInfoPolicy.name: NoInfoPolicy,
    ThresholdPolicy.name: ThresholdPolicy,
    OraclePolicy.name: OraclePolicy,
}
"""Registered policy names -> classes."""


def _register_pomdp() -> None:
    # Imported here, after POLICIES exists, so the POMDP package can use the NeSy pieces.
    from nesy_maniskill.policies.pomdp import DESPOTPolicy, POMCPPolicy

    POLICIES[POMCPPolicy.name] = POMCPPolicy
    POLICIES[DESPOTPolicy.name] = DESPOTPolicy


_register_pomdp()


def make_policy(name: str, **settings: Any) -> Policy:
    """Build a registered policy; ``settings`` override its config's defaults."""
    try:
        cls = POLICIES[name]
    except KeyError:
        raise ValueError(f"unknown policy {name!r}; valid choices: {sorted(POLICIES)}") from None
    try:
        return cls(**settings)
    except TypeError as e:
        raise ValueError(f"bad settings for policy {name!r}: {e}") from None


def load_policy_config(path: str | Path) -> dict[str, Any]:
    """Read a policy config YAML (e.g. ``policies/nesy.yaml``) into settings for :func:`make_policy`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy config {path} does not exist")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"policy config {path} must be a mapping of settings, got {type(data).__name__}")
    return data


__all__ = ["POLICIES", "Decision", "NesyConfig", "Policy", "load_policy_config", "make_policy"]
