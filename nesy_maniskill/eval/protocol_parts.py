"""The parts of an evaluation protocol and how each YAML key is read into one.

:class:`~nesy_maniskill.eval.protocol.Protocol` assembles a protocol from its keys;
:class:`FieldReader` validates each of them — scalars, names checked against the code's
registries, policy entries with their config files and settings, the translator, task
variants, video entries — into the typed parts defined here, and says in every error
which file and key it means.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from nesy_maniskill.errors import UserError
from nesy_maniskill.eval.settings import (
    freeze_settings,
    merge_settings,
    thaw_settings,
    validate_settings,
)
from nesy_maniskill.tasks.config import DEFAULT_CAMERA_SIZE, ROBOTS, EnvConfig
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR, available_sensors

if TYPE_CHECKING:
    from nesy_maniskill.tasks.suite import TaskSuite, TaskVariant

POLICY_KEYS = ("name", "label", "config", "settings")
VIDEO_KEYS = ("task", "robot", "policy", "trial")


class ProtocolError(UserError, ValueError):
    """A protocol file or mapping that cannot be run; the message says what and where."""


# ---------------------------------------------------------------------- registries
def valid_robots() -> list[str]:
    return list(ROBOTS)


def valid_object_sets() -> list[str]:
    from nesy_maniskill.tasks.objects import OBJECT_SETS

    return list(OBJECT_SETS)


def valid_sensors() -> list[str]:
    return available_sensors()


def valid_translators() -> list[str]:
    from nesy_maniskill.perception.registry import available_translators

    return available_translators()


def registered_policies() -> list[str]:
    from nesy_maniskill.policies import available_policies

    return available_policies()


LEVEL_KEYS = ("sensor", "domain_randomization", "camera_size")


# ---------------------------------------------------------------------- parts
@dataclass(frozen=True)
class PolicyEntry:
    """One compared policy: its registered ``name``, results ``label`` and settings."""

    name: str
    label: str
    settings: tuple[tuple[str, Any], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "label": self.label, "settings": thaw_settings(self.settings)}


@dataclass(frozen=True)
class TranslatorEntry:
    name: str = "geometric"
    settings: tuple[tuple[str, Any], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "settings": thaw_settings(self.settings)}


@dataclass(frozen=True)
class SensorLevel:
    """One perception-quality level of a protocol: the envs' sensor model, domain
    randomization and scene-camera resolution (fewer pixels per face, as from further away).

    A protocol with ``sensor_levels`` runs every task at every level, as the task
    ``<task>@<level>`` (:func:`level_task`), so that each level is a cell of its own with
    its own paired seeds, and the report and store need no new axis."""

    name: str
    sensor: str = DEFAULT_SENSOR
    domain_randomization: bool = False
    camera_size: int = DEFAULT_CAMERA_SIZE

    def world(self, base: EnvConfig) -> EnvConfig:
        """``base`` at this level: its sensor settings replaced by the level's."""
        return replace(base, sensor=self.sensor, domain_randomization=self.domain_randomization,
                       camera_size=self.camera_size)

    def to_dict(self) -> dict[str, Any]:
        return {"sensor": self.sensor, "domain_randomization": self.domain_randomization,
                "camera_size": self.camera_size}


def level_task(task: str, level: str) -> str:
    """The task name a level's episodes are stored and reported under."""
    return f"{task}@{level}"


def split_task(stored: str) -> tuple[str, str | None]:
    """The inverse of :func:`level_task`: ``"simple_stack@noisy"`` -> ``("simple_stack",
    "noisy")``; a task without a level -> ``(task, None)``."""
    task, sep, level = stored.rpartition("@")
    return (task, level) if sep else (stored, None)


@dataclass(frozen=True)
class VideoEntry:
    """Which episodes to record; a field left ``None`` matches every value."""

    task: str | None = None
    robot: str | None = None
    policy: str | None = None  # a policy label
    trial: int | None = None

    def matches(self, task: str, robot: str, label: str, trial: int) -> bool:
        return all(
            want is None or want == got
            for want, got in ((self.task, task), (self.robot, robot), (self.policy, label), (self.trial, trial))
        )

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in VIDEO_KEYS if getattr(self, k) is not None}


# ---------------------------------------------------------------------- reading
class FieldReader:
    """Validation of a protocol's keys one by one, every error prefixed by the file it came
    from; ``base_dir`` (the protocol's folder, if it came from a file) anchors relative paths.

    A ``stored`` reader reads a run folder's protocol back: its names were checked against the
    registries and its settings resolved when it ran, so they are taken as stored, not checked
    against this code's registries again (a plug-in since uninstalled must not make its results
    unreadable, and a policy whose fixed settings changed since must not re-resolve stored
    settings into others, whose episodes would not be the stored ones). Its form is still checked."""

    def __init__(self, base_dir: Path | None, source: str, stored: bool = False) -> None:
        self.base_dir, self.source, self.stored = base_dir, source, stored

    def error(self, message: str) -> ProtocolError:
        return ProtocolError(f"{self.source}: {message}")

    # ------------------------------------------------------------------ scalars
    def integer(self, key: str, value: Any, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{key} must be an integer, got {value!r}")
        if value < minimum:
            raise self.error(f"{key} must be >= {minimum}, got {value}")
        return value

    def flag(self, key: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.error(f"{key} must be true or false, got {value!r}")
        return value

    def choice(self, key: str, value: Any, valid: Sequence[str]) -> str:
        if value not in valid:
            raise self.error(f"unknown {key} {value!r}; valid choices: {list(valid)}")
        return value

    def known(self, key: str, value: Any, registry: Callable[[], Sequence[str]]) -> str:
        """A name from one of the code's registries (``registry`` lists them); a stored
        reader only checks that it is a name."""
        if not self.stored:
            return self.choice(key, value, registry())
        if not isinstance(value, str) or not value:
            raise self.error(f"{key} must be a name, got {value!r}")
        return value

    def camera_size(self, value: Any) -> int:
        size = self.integer("camera_size", value, minimum=32)
        if size > 1024:
            raise self.error(f"camera_size must be <= 1024 pixels, got {size}")
        return size

    def sensor_levels(self, value: Any) -> tuple[SensorLevel, ...]:
        """``{name: {sensor: S, domain_randomization: B, camera_size: N}, ...}``."""
        if not isinstance(value, Mapping) or not value:
            raise self.error("sensor_levels must be a non-empty mapping of level names to settings, "
                             f"e.g. {{noisy: {{sensor: noisy}}}}, got {value!r}")
        out = []
        for name, entry in value.items():
            if not isinstance(name, str) or not name or any(c in name for c in "@/ "):
                raise self.error(f"sensor level names must be non-empty strings without '@', '/' or spaces, got {name!r}")
            entry = entry or {}
            if not isinstance(entry, Mapping):
                raise self.error(f"sensor level {name!r} must be a mapping of {list(LEVEL_KEYS)}, got {entry!r}")
            unknown = sorted(set(entry) - set(LEVEL_KEYS))
            if unknown:
                raise self.error(f"sensor level {name!r}: unknown key(s) {unknown}; valid keys: {list(LEVEL_KEYS)}")
            out.append(SensorLevel(
                name=name,
                sensor=self.known("sensor", entry.get("sensor", DEFAULT_SENSOR), valid_sensors),
                domain_randomization=self.flag("domain_randomization", entry.get("domain_randomization", False)),
                camera_size=self.camera_size(entry.get("camera_size", DEFAULT_CAMERA_SIZE)),
            ))
        return tuple(out)

    def names(self, key: str, value: Any, registry: Callable[[], Sequence[str]]) -> tuple[str, ...]:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.error(f"{key} must be a non-empty list, got {value!r}")
        singular = key[:-1]
        out = tuple(self.known(singular, v, registry) for v in value)
        if len(set(out)) != len(out):
            raise self.error(f"{key} lists a name twice: {list(out)}")
        return out

    def settings(self, where: str, value: Any) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise self.error(f"{where} settings must be a mapping of names to values, got {value!r}")
        return dict(value)

    # ------------------------------------------------------------------ parts
    def policies(self, value: Any) -> tuple[PolicyEntry, ...]:
        if not isinstance(value, list) or not value:
            raise self.error(f"policies must be a non-empty list, got {value!r}")
        entries = []
        for item in value:
            item = {"name": item} if isinstance(item, str) else item
            if not isinstance(item, Mapping) or "name" not in item:
                raise self.error(f"a policy entry must be a name or a mapping with 'name', got {item!r}")
            unknown = sorted(set(item) - set(POLICY_KEYS))
            if unknown:
                raise self.error(f"policy entry {item!r} has unknown key(s) {unknown}; valid: {list(POLICY_KEYS)}")
            name = self.known("policy", item["name"], registered_policies)
            label = item.get("label", name)
            if not isinstance(label, str) or not label.strip():
                raise self.error(f"policy label must be a non-empty string, got {label!r}")
            settings = self.policy_file(item["config"]) if item.get("config") is not None else {}
            settings = merge_settings(settings, self.settings(f"policy {label!r}", item.get("settings")))
            try:
                settings = settings if self.stored else validate_settings("policy", name, settings)
            except ValueError as e:
                raise self.error(f"policy {label!r}: {e}") from None
            entries.append(PolicyEntry(name, label, freeze_settings(settings)))
        labels = [e.label for e in entries]
        if len(set(labels)) != len(labels):
            raise self.error(f"policy labels must be unique (add 'label:' to repeated policies), got {labels}")
        return tuple(entries)

    def policy_file(self, value: Any) -> dict[str, Any]:
        if not isinstance(value, str):
            raise self.error(f"policy config must be a path to a YAML file, got {value!r}")
        found = self.find_file("policy config", value)
        from nesy_maniskill.policies import load_policy_config

        try:
            return dict(load_policy_config(found))
        except yaml.YAMLError as e:
            raise self.error(f"malformed YAML in policy config {found}: {e}") from None
        except ValueError as e:
            raise self.error(str(e)) from None

    def task_suite(self, suite: Any, inline: Any) -> TaskSuite:
        """The tasks a protocol may run: the registered ones, its suite file's variants and
        its inline ones, as one suite named after the protocol's source."""
        from nesy_maniskill.tasks.suite import TaskSuite, TaskSuiteError, variant_from_dict

        out: dict[str, TaskVariant] = {}
        if suite is not None:
            if not isinstance(suite, str):
                raise self.error(f"suite must be a path to a task suite YAML file, got {suite!r}")
            try:
                out.update((v.name, v) for v in TaskSuite.load(self.find_file("task suite", suite)).variants)
            except TaskSuiteError as e:
                raise self.error(str(e)) from None
        if inline is not None:
            if not isinstance(inline, Mapping):
                raise self.error(f"task_variants must be a mapping of task names to settings, got {inline!r}")
            for name, entry in inline.items():
                if name in out:
                    raise self.error(f"task {name!r} is defined both in the suite and in task_variants")
                out[str(name)] = variant_from_dict(str(name), entry, self.error)
        return TaskSuite(name=self.source, variants=tuple(out.values()))

    def find_file(self, what: str, value: str) -> Path:
        """A relative path next to the protocol, in its parent folder, or in the current directory."""
        path = Path(value)
        bases = [] if path.is_absolute() else [b for b in (self.base_dir, self.base_dir and self.base_dir.parent) if b]
        tried = [b / path for b in bases] + [path]
        found = next((p for p in tried if p.is_file()), None)
        if found is None:
            raise self.error(f"{what} file not found: {value} (tried {[str(p) for p in tried]})")
        return found

    def translator(self, value: Any) -> TranslatorEntry:
        if isinstance(value, str):
            value = {"name": value}
        if not isinstance(value, Mapping) or "name" not in value:
            raise self.error(f"translator must be a name or a mapping with 'name', got {value!r}")
        unknown = sorted(set(value) - {"name", "settings"})
        if unknown:
            raise self.error(f"translator has unknown key(s) {unknown}; valid: ['name', 'settings']")
        name = self.known("translator", value["name"], valid_translators)
        settings = self.settings("translator", value.get("settings"))
        try:
            settings = settings if self.stored else validate_settings("translator", name, settings)
        except ValueError as e:
            raise self.error(str(e)) from None
        return TranslatorEntry(name, freeze_settings(settings))

    def num_objects(self, value: Any) -> int | tuple[int, int] | None:
        if value is None:
            return None
        from nesy_maniskill.tasks.scenes import check_num_objects

        try:
            lo, hi = check_num_objects(value)
        except ValueError as e:
            raise self.error(str(e)) from None
        return lo if isinstance(value, int) else (lo, hi)

    def goal_template(self, value: Any) -> str | None:
        if value is None:
            return None
        if not isinstance(value, str):
            raise self.error(f"goal_template must be a string such as 'On(A,B), On(C,D)', got {value!r}")
        from nesy_maniskill.tasks.scenes import GoalTemplate

        try:
            GoalTemplate.parse(value)
        except ValueError as e:
            raise self.error(f"bad goal_template {value!r}: {e}") from None
        return value

    def videos(
        self, value: Any, tasks: Sequence[str], robots: Sequence[str], labels: Sequence[str]
    ) -> tuple[VideoEntry, ...]:
        if not isinstance(value, list):
            raise self.error(f"videos must be a list of mappings, got {value!r}")
        out = []
        for item in value:
            if not isinstance(item, Mapping) or not item:
                raise self.error(f"a video entry must be a non-empty mapping of {list(VIDEO_KEYS)}, got {item!r}")
            unknown = sorted(set(item) - set(VIDEO_KEYS))
            if unknown:
                raise self.error(f"video entry {dict(item)} has unknown key(s) {unknown}; valid: {list(VIDEO_KEYS)}")
            for key, valid in (("task", tasks), ("robot", robots), ("policy", labels)):
                if key in item:
                    self.choice(f"video {key}", item[key], valid)
            if "trial" in item:
                self.integer("video trial", item["trial"], minimum=0)
            out.append(VideoEntry(**dict(item)))
        return tuple(out)
