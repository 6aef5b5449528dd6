"""Translators by name: ``make_translator("geometric")``, ``make_translator("noisy", logit_std=2)``.

Each entry pairs a translator class with the frozen dataclass of its settings (or
none), so settings are checked in one place: unknown names and malformed values raise
``ValueError`` naming the valid choices. Other modules add translators with
:func:`register_translator`; a module ``nesy_maniskill.perception.translator`` (or
``translator_<name>``), where the learned translator is meant to live, is imported on
the first request for a name that is not registered yet, so it can register itself
without the caller importing it.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from nesy_maniskill.perception.base import Translator
from nesy_maniskill.perception.geometric import GeometricConfig, GeometricTranslator
from nesy_maniskill.perception.oracle import NoiseConfig, NoisyTranslator, OracleTranslator

PLUGIN_PACKAGE = "nesy_maniskill.perception"


@dataclass(frozen=True)
class TranslatorEntry:
    """How to build one named translator: ``factory(config)`` or ``factory()``."""

    factory: Callable[..., Translator]
    config: type | None = None
    description: str = ""


_REGISTRY: dict[str, TranslatorEntry] = {
    "geometric": TranslatorEntry(
        GeometricTranslator, GeometricConfig, "depth + segmentation geometry (default)"
    ),
    "oracle": TranslatorEntry(
        OracleTranslator, None, "true state as certainties (reads the simulator)"
    ),
    "noisy": TranslatorEntry(
        NoisyTranslator, NoiseConfig, "true state through a noise model (reads the simulator)"
    ),
}


def register_translator(
    name: str,
    factory: Callable[..., Translator],
    config: type | None = None,
    description: str = "",
    replace: bool = False,
) -> None:
    """Make ``make_translator(name, **settings)`` build ``factory(config(**settings))``."""
    if not name or not name.isidentifier():
        raise ValueError(f"translator names must be identifiers, got {name!r}")
    if name in _REGISTRY and not replace:
        raise ValueError(f"translator {name!r} is already registered (pass replace=True)")
    if config is not None and not dataclasses.is_dataclass(config):
        raise TypeError(f"config of translator {name!r} must be a dataclass type, got {config!r}")
    _REGISTRY[name] = TranslatorEntry(factory, config, description)


def available_translators() -> list[str]:
    """Registered names, after loading the plugin module that registers ``learned``."""
    _load_plugin("learned")
    return sorted(_REGISTRY)


def translator_settings(name: str) -> list[str]:
    """The setting names ``make_translator(name, ...)`` accepts."""
    if name not in _REGISTRY and isinstance(name, str) and name.isidentifier():
        _load_plugin(name)
    if name not in _REGISTRY:
        raise ValueError(f"unknown translator {name!r}; valid choices: {available_translators()}")
    config = _REGISTRY[name].config
    return [] if config is None else [f.name for f in dataclasses.fields(config) if f.init]


def _load_plugin(name: str) -> None:
    for module in (f"{PLUGIN_PACKAGE}.translator_{name}", f"{PLUGIN_PACKAGE}.translator"):
        if name in _REGISTRY:
            return
        if importlib.util.find_spec(module) is not None:
            importlib.import_module(module)


def make_translator(name: str, **settings: Any) -> Translator:
    """The translator registered as ``name``, built with ``settings``."""
    if name not in _REGISTRY and isinstance(name, str) and name.isidentifier():
        _load_plugin(name)
    if name not in _REGISTRY:
        raise ValueError(f"unknown translator {name!r}; valid choices: {available_translators()}")
    entry = _REGISTRY[name]
    if entry.config is None:
        if settings:
            raise ValueError(f"translator {name!r} takes no settings, got {sorted(settings)}")
        return entry.factory()
    valid = translator_settings(name)
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        raise ValueError(f"unknown setting(s) {unknown} for translator {name!r}; valid: {valid}")
    return entry.factory(entry.config(**settings))
