"""Translators by name: ``make_translator("geometric")``, ``make_translator("noisy", logit_std=2)``.

A translator registers where it is defined, with the frozen dataclass of its settings
(or none) and a one-line description::

    @register_translator("noisy", config=NoiseConfig, description="true state through a noise model")
    class NoisyTranslator(Translator): ...

so settings are checked in one place: unknown names and malformed values raise
``ValueError`` naming the valid choices. The built-in translators' modules
(:data:`BUILTIN_MODULES`) are imported when the registry is first read; another installed
package adds one through the ``nesy_maniskill.translators`` entry-point group (see
:mod:`nesy_maniskill.plugins`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from nesy_maniskill.perception.base import Translator
from nesy_maniskill.plugins import Registry, check_name

ENTRY_POINT_GROUP = "nesy_maniskill.translators"


@dataclass(frozen=True)
class TranslatorEntry:
    """How to build one named translator: ``factory(config)``, or ``factory()`` without config."""

    factory: Callable[..., Translator]
    config: type | None = None
    description: str = ""


BUILTIN_MODULES = (
    "nesy_maniskill.perception.geometric",
    "nesy_maniskill.perception.oracle",
    "nesy_maniskill.perception.learned.translator",
    "nesy_maniskill.perception.rgbd.translator",
    "nesy_maniskill.perception.learned.sensor_translator",
    "nesy_maniskill.perception.baselines.translator",
    "nesy_maniskill.perception.baselines.nsvqa",
)
"""The modules whose decorators register ``geometric``, ``oracle``, ``noisy``, ``learned``,
``rgbd``, ``learned-rgbd`` and the baselines ``ltn``, ``predinet``, ``ns-vqa``."""

_REGISTRY: Registry[TranslatorEntry] = Registry(
    "translator", ENTRY_POINT_GROUP, "register_translator", builtins=BUILTIN_MODULES
)

F = TypeVar("F", bound=Callable[..., Translator])


def register_translator(
    name: str, config: type | None = None, description: str = "", replace: bool = False
) -> Callable[[F], F]:
    """Decorator of a translator class (or factory): ``make_translator(name, **settings)``
    builds ``factory(config(**settings))``, or ``factory()`` when ``config`` is ``None``.

    A decorated :class:`Translator` subclass gets the registered name as its ``name``.
    """
    check_name("translator", name)
    if config is not None and not (isinstance(config, type) and dataclasses.is_dataclass(config)):
        raise TypeError(f"config of translator {name!r} must be a dataclass type, got {config!r}")

    def register(factory: F) -> F:
        if not callable(factory):
            raise TypeError(f"translator {name!r} must be a class or factory, got {factory!r}")
        _REGISTRY.add(name, TranslatorEntry(factory, config, description), replace=replace)
        if isinstance(factory, type) and issubclass(factory, Translator):
            factory.name = name
        return factory

    return register


def available_translators() -> list[str]:
    """Every registered translator name (installed plug-ins included)."""
    return _REGISTRY.names()


def translator_description(name: str) -> str:
    """The one-line description ``name`` was registered with."""
    return _REGISTRY.get(name).description


def translator_privileged(name: str) -> bool:
    """Whether ``name`` reads anything of the simulator beyond a real robot's sensors
    (:attr:`Translator.privileged`); factories that are not Translator classes count as
    privileged, since nothing says they are not."""
    factory = _REGISTRY.get(name).factory
    return bool(getattr(factory, "privileged", True))


def translator_settings(name: str) -> list[str]:
    """The setting names ``make_translator(name, ...)`` accepts."""
    config = _REGISTRY.get(name).config
    return [] if config is None else [f.name for f in dataclasses.fields(config) if f.init]


def make_translator(name: str, **settings: Any) -> Translator:
    """The translator registered as ``name``, built with ``settings``."""
    entry = _REGISTRY.get(name)
    if entry.config is None:
        if settings:
            raise ValueError(f"translator {name!r} takes no settings, got {sorted(settings)}")
        return entry.factory()
    valid = translator_settings(name)
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        raise ValueError(f"unknown setting(s) {unknown} for translator {name!r}; valid: {valid}")
    return entry.factory(entry.config(**settings))
