"""Evaluation protocols: which episodes to run, declared in a YAML file under ``eval/``.

A protocol is the unit of comparison. Every policy sees the same seeds
(``seed_base + trial``) in every task x robot cell, so results are paired and the
paired tests in :mod:`nesy_maniskill.eval.stats` apply. The protocol's *config hash*
is stored with every result row: a row only counts for the protocol that produced it.

YAML layout (every key except ``name``, ``tasks``, ``robots``, ``policies`` and
``trials`` is optional)::

    name: smoke
    description: free text
    suite: tasks/stacking.yaml            # task variants, see nesy_maniskill.tasks.suite
    tasks: [simple_stack, complex_stack]  # registered tasks (nesy_maniskill.tasks.TASKS) or the suite's
    robots: [panda]                       # NeSyStackEnv.SUPPORTED_ROBOTS
    policies:
      - nesy                              # a registered name: default settings
      - {name: nesy, config: policies/nesy.yaml}      # settings from a file ...
      - {name: symbolic-threshold, label: thr, settings: {max_retries: 0}}  # ... or inline
    translator: geometric                 # or {name: noisy, settings: {logit_std: 2.0}}
    object_set: auto                      # auto | ycb | primitive
    num_objects: 4                        # an int or [low, high]; default: the task's
    goal_template: "On(A,B), On(C,D)"     # default: the task's
    task_variants: {tiny_stack: {env: simple_stack, num_objects: 3}}   # inline variants
    trials: 50
    seed_base: 0
    max_actions: 20
    workers: 2                            # default for --workers
    videos: [{task: simple_stack, robot: panda, policy: nesy, trial: 0}]

A task variant's own ``num_objects`` / ``goal_template`` take precedence over the
protocol-wide ones, which apply to every task that does not fix its own.

A policy entry's ``label`` (default: its name) names it in results, so one policy can
appear twice with different settings; settings from ``config`` are overridden by inline
``settings``. Relative ``config`` paths are looked up next to the protocol file, then in
its parent folder (so ``eval/x.yaml`` can name ``policies/nesy.yaml``), then in the
current directory; ``suite`` paths the same way. A run folder keeps the protocol with
the settings resolved (policy files and the variants it runs inlined as ``task_variants``),
so it does not depend on the files it was read from.

Names are checked against the code's registries when the protocol is loaded; the
translator's settings are checked by :meth:`Protocol.check_runnable` just before running.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from nesy_maniskill.eval.episode import EpisodeSpec
from nesy_maniskill.eval.settings import freeze_settings, thaw_settings

if TYPE_CHECKING:
    from nesy_maniskill.tasks.suite import TaskSuite, TaskVariant

REQUIRED_KEYS = ("name", "tasks", "robots", "policies", "trials")
OPTIONAL_KEYS = (
    "description", "translator", "object_set", "num_objects", "goal_template",
    "seed_base", "max_actions", "workers", "videos", "suite", "task_variants",
)
EXECUTION_KEYS = ("description", "workers", "videos")
"""Keys that change how a run is executed or described, not its results: not hashed."""

POLICY_KEYS = ("name", "label", "config", "settings")
VIDEO_KEYS = ("task", "robot", "policy", "trial")


class ProtocolError(ValueError):
    """A protocol file or mapping that cannot be run; the message says what and where."""


# ---------------------------------------------------------------------- registries
def valid_robots() -> list[str]:
    from nesy_maniskill.tasks.base import NeSyStackEnv

    return list(NeSyStackEnv.SUPPORTED_ROBOTS)


def valid_object_sets() -> list[str]:
    from nesy_maniskill.tasks.objects import OBJECT_SETS

    return list(OBJECT_SETS)


def valid_translators() -> list[str]:
    from nesy_maniskill.perception.registry import available_translators

    return available_translators()


def registered_policies() -> list[str]:
    from nesy_maniskill.policies import available_policies

    return available_policies()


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


@dataclass(frozen=True)
class Job:
    """One episode of a protocol, with what the store and the recorder need besides the spec."""

    spec: EpisodeSpec
    label: str
    trial: int
    record_video: bool = False

    @property
    def key(self) -> tuple[str, str, str, int]:
        """The results-store key: (task, robot, policy label, seed)."""
        return (self.spec.task, self.spec.robot, self.label, self.spec.seed)


# ---------------------------------------------------------------------- protocol
@dataclass(frozen=True)
class Protocol:
    """A validated evaluation protocol (see the module docstring for the YAML layout)."""

    name: str
    tasks: tuple[str, ...]
    robots: tuple[str, ...]
    policies: tuple[PolicyEntry, ...]
    trials: int
    translator: TranslatorEntry = field(default_factory=TranslatorEntry)
    object_set: str = "auto"
    num_objects: int | tuple[int, int] | None = None
    goal_template: str | None = None
    seed_base: int = 0
    max_actions: int = 20
    workers: int = 1
    videos: tuple[VideoEntry, ...] = ()
    description: str = ""
    variants: tuple[TaskVariant, ...] = ()
    """Definitions of the tasks that are variants, not registered tasks as they are."""

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, path: str | Path) -> Protocol:
        """Read and validate a protocol YAML file."""
        path = Path(path)
        if not path.is_file():
            raise ProtocolError(f"protocol file not found: {path}")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as e:
            raise ProtocolError(f"malformed YAML in protocol {path}: {e}") from None
        return cls.from_dict(data, base_dir=path.parent, source=str(path))

    @classmethod
    def from_dict(
        cls, data: Any, base_dir: str | Path | None = None, source: str = "<protocol>"
    ) -> Protocol:
        """Validate a protocol mapping; ``base_dir`` anchors relative policy config paths."""
        return _Parser(Path(base_dir) if base_dir is not None else None, source).protocol(data)

    # ------------------------------------------------------------------ contents
    def seeds(self) -> list[int]:
        """The seeds every policy runs in every cell (paired across policies)."""
        return [self.seed_base + t for t in range(self.trials)]

    def jobs(self) -> list[Job]:
        """All episodes, cell by cell (task, robot), trial by trial, policy by policy.

        Trial-major order inside a cell means an interrupted run still holds complete
        pairs of policies on its first seeds.
        """
        out = []
        variants = {v.name: v for v in self.variants}
        for task in self.tasks:
            variant = variants.get(task)
            num_objects, goal_template, env_task = self.num_objects, self.goal_template, None
            if variant is not None:
                env_task = variant.env
                num_objects = variant.num_objects if variant.num_objects is not None else num_objects
                goal_template = variant.goal_template or goal_template
            for robot in self.robots:
                for trial, seed in enumerate(self.seeds()):
                    for entry in self.policies:
                        spec = EpisodeSpec(
                            task=task, robot=robot, policy=entry.name, seed=seed,
                            translator=self.translator.name, object_set=self.object_set,
                            num_objects=num_objects, goal_template=goal_template,
                            max_actions=self.max_actions, policy_config=entry.settings,
                            translator_config=self.translator.settings, env_task=env_task,
                        )
                        video = any(v.matches(task, robot, entry.label, trial) for v in self.videos)
                        out.append(Job(spec, entry.label, trial, video))
        return out

    def episodes(self) -> list[EpisodeSpec]:
        return [job.spec for job in self.jobs()]

    def labels(self) -> list[str]:
        return [p.label for p in self.policies]

    # ------------------------------------------------------------------ identity
    def to_dict(self) -> dict[str, Any]:
        """The protocol as YAML-safe data, with policy settings resolved (files inlined).

        ``task_variants`` is left out when there are none, so that protocols running only
        registered tasks keep the config hash they had before variants existed.
        """
        out = {
            "name": self.name,
            "description": self.description,
            "tasks": list(self.tasks),
            "robots": list(self.robots),
            "policies": [p.to_dict() for p in self.policies],
            "translator": self.translator.to_dict(),
            "object_set": self.object_set,
            "num_objects": list(self.num_objects) if isinstance(self.num_objects, tuple) else self.num_objects,
            "goal_template": self.goal_template,
            "trials": self.trials,
            "seed_base": self.seed_base,
            "max_actions": self.max_actions,
            "workers": self.workers,
            "videos": [v.to_dict() for v in self.videos],
        }
        if self.variants:
            out["task_variants"] = {v.name: v.to_dict() for v in self.variants}
        return out

    def hashed_dict(self) -> dict[str, Any]:
        """What determines the results (everything but :data:`EXECUTION_KEYS`)."""
        return {k: v for k, v in self.to_dict().items() if k not in EXECUTION_KEYS}

    @property
    def config_hash(self) -> str:
        blob = json.dumps(self.hashed_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def differences(self, other: Protocol) -> list[str]:
        """Human-readable list of the result-determining fields in which two protocols differ."""
        mine, theirs = self.hashed_dict(), other.hashed_dict()
        keys = [*mine, *(k for k in theirs if k not in mine)]
        return [
            f"{k}: {mine.get(k)!r} -> {theirs.get(k)!r}" for k in keys if mine.get(k) != theirs.get(k)
        ]

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    # ------------------------------------------------------------------ run-time checks
    def check_runnable(self) -> None:
        """Fail before any episode runs if the translator's settings are invalid (they would
        otherwise fail every episode; building a translator is too slow for loading)."""
        from nesy_maniskill.perception.registry import make_translator

        make_translator(self.translator.name, **thaw_settings(self.translator.settings))


class _Parser:
    """Validation of a protocol mapping, with every error prefixed by the file it came from."""

    def __init__(self, base_dir: Path | None, source: str) -> None:
        self.base_dir, self.source = base_dir, source

    def error(self, message: str) -> ProtocolError:
        return ProtocolError(f"{self.source}: {message}")

    def protocol(self, data: Any) -> Protocol:
        if not isinstance(data, Mapping):
            raise self.error(f"a protocol must be a mapping of keys, got {type(data).__name__}")
        missing = [k for k in REQUIRED_KEYS if k not in data]
        if missing:
            raise self.error(f"missing required key(s) {missing}")
        unknown = sorted(set(data) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
        if unknown:
            raise self.error(f"unknown key(s) {unknown}; valid keys: {[*REQUIRED_KEYS, *OPTIONAL_KEYS]}")
        name = data["name"]
        if not isinstance(name, str) or not name.strip() or "/" in name:
            raise self.error(f"name must be a non-empty string without '/', got {name!r}")
        suite = self.task_suite(data.get("suite"), data.get("task_variants"))
        tasks = self.names("tasks", data["tasks"], suite.names())
        robots = self.names("robots", data["robots"], valid_robots())
        policies = self.policies(data["policies"])
        object_set = self.choice("object_set", data.get("object_set", "auto"), valid_object_sets())
        protocol = Protocol(
            name=name,
            description=str(data.get("description") or ""),
            tasks=tasks,
            robots=robots,
            policies=policies,
            trials=self.integer("trials", data["trials"], minimum=1),
            translator=self.translator(data.get("translator", "geometric")),
            object_set=object_set,
            num_objects=self.num_objects(data.get("num_objects")),
            goal_template=self.goal_template(data.get("goal_template")),
            seed_base=self.integer("seed_base", data.get("seed_base", 0), minimum=0),
            max_actions=self.integer("max_actions", data.get("max_actions", 20), minimum=1),
            workers=self.integer("workers", data.get("workers", 1), minimum=0),
            videos=(),
            variants=tuple(v for v in map(suite.get, tasks) if not v.is_builtin),
        )
        labels = protocol.labels()
        videos = self.videos(data.get("videos") or [], tasks, robots, labels)
        return replace(protocol, videos=videos)

    # ------------------------------------------------------------------ scalars
    def integer(self, key: str, value: Any, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{key} must be an integer, got {value!r}")
        if value < minimum:
            raise self.error(f"{key} must be >= {minimum}, got {value}")
        return value

    def choice(self, key: str, value: Any, valid: Sequence[str]) -> str:
        if value not in valid:
            raise self.error(f"unknown {key} {value!r}; valid choices: {list(valid)}")
        return value

    def names(self, key: str, value: Any, valid: Sequence[str]) -> tuple[str, ...]:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.error(f"{key} must be a non-empty list, got {value!r}")
        singular = key[:-1]
        out = tuple(self.choice(singular, v, valid) for v in value)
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
        known = registered_policies()
        entries = []
        for item in value:
            item = {"name": item} if isinstance(item, str) else item
            if not isinstance(item, Mapping) or "name" not in item:
                raise self.error(f"a policy entry must be a name or a mapping with 'name', got {item!r}")
            unknown = sorted(set(item) - set(POLICY_KEYS))
            if unknown:
                raise self.error(f"policy entry {item!r} has unknown key(s) {unknown}; valid: {list(POLICY_KEYS)}")
            name = self.choice("policy", item["name"], known)
            label = item.get("label", name)
            if not isinstance(label, str) or not label.strip():
                raise self.error(f"policy label must be a non-empty string, got {label!r}")
            settings = self.policy_file(item["config"]) if item.get("config") is not None else {}
            settings.update(self.settings(f"policy {label!r}", item.get("settings")))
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
        name = self.choice("translator", value["name"], valid_translators())
        return TranslatorEntry(name, freeze_settings(self.settings("translator", value.get("settings"))))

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
