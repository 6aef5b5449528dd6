"""Policies by name: ``@register_policy("nesy")`` on the class, ``make_policy("nesy", tau_plan=0.8)``.

The built-in policies register where they are defined (:mod:`.nesy`, :mod:`.pomdp.policy`);
another installed package adds one through the ``nesy_maniskill.policies`` entry-point
group (see :mod:`nesy_maniskill.plugins`), and protocols can then name it like any other.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml

from nesy_maniskill.plugins import Registry, check_name
from nesy_maniskill.policies.base import Policy

ENTRY_POINT_GROUP = "nesy_maniskill.policies"

_REGISTRY: Registry[type[Policy]] = Registry("policy", ENTRY_POINT_GROUP, "register_policy")

P = TypeVar("P", bound=type[Policy])


def register_policy(name: str, replace: bool = False) -> Callable[[P], P]:
    """Class decorator: make ``make_policy(name, **settings)`` build ``cls(**settings)``.

    The registered name becomes the class's :attr:`Policy.name`, so the two cannot disagree.
    """
    check_name("policy", name)

    def register(cls: P) -> P:
        if not (isinstance(cls, type) and issubclass(cls, Policy)):
            raise TypeError(f"policy {name!r} must be a Policy subclass, got {cls!r}")
        _REGISTRY.add(name, cls, replace=replace)
        cls.name = name
        return cls

    return register


def available_policies() -> list[str]:
    """Every registered policy name (installed plug-ins included)."""
    return _REGISTRY.names()


def make_policy(name: str, **settings: Any) -> Policy:
    """Build a registered policy; ``settings`` override its config's defaults. Unknown names
    raise ``ValueError`` with the valid choices."""
    cls = _REGISTRY.get(name)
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
