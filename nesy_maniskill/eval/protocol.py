"""Evaluation protocols: which episodes to run, declared in a YAML file under ``eval/``.

A protocol is the unit of comparison. Every policy sees the same seeds
(``seed_base + trial``) in every task x robot cell, so results are paired and the
paired tests in :mod:`nesy_maniskill.eval.stats` apply. The protocol's *config hash*
names it (summary.json, and every result row it ran); a stored row counts for any
protocol that has a job of the row's key and episode spec (:mod:`nesy_maniskill.eval.identity`).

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
    sensor: noisy                         # ideal | noisy | stereo (nesy_maniskill.tasks.sensors)
    domain_randomization: true            # lighting and scene-camera pose per episode
    camera_size: 112                      # scene and wrist cameras' pixels (default 224)
    sensor_levels:                        # instead of the three above: every task at each level,
      noisy: {sensor: noisy, domain_randomization: true}        # stored as task "<task>@noisy"
      noisy-112: {sensor: noisy, domain_randomization: true, camera_size: 112}

A task variant's own ``num_objects`` / ``goal_template`` take precedence over the
protocol-wide ones, which apply to every task that does not fix its own.

A policy entry's ``label`` (default: its name) names it in results, so one policy can
appear twice with different settings; settings from ``config`` are overridden by inline
``settings``. Relative ``config`` paths are looked up next to the protocol file, then in
its parent folder (so ``eval/x.yaml`` can name ``policies/nesy.yaml``), then in the
current directory; ``suite`` paths the same way. A run folder keeps the protocol with
the settings resolved (policy files and the variants it runs inlined as ``task_variants``),
so it does not depend on the files it was read from.

Names and setting names are checked against the code's registries when the protocol is
loaded (:func:`~nesy_maniskill.eval.settings.validate_settings`); policy settings are stored as the policy runs them
(``nesy-noinfo`` always runs with ``info_gathering: false``, whatever its config file
says); the translator's setting values are checked by :meth:`Protocol.check_runnable`
just before running, since building a translator can be slow.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from nesy_maniskill.eval.episode import EpisodeSpec
from nesy_maniskill.eval.protocol_parts import (
    LEVEL_KEYS,
    FieldReader,
    PolicyEntry,
    ProtocolError,
    SensorLevel,
    TranslatorEntry,
    VideoEntry,
    level_task,
    valid_object_sets,
    valid_robots,
    valid_sensors,
)
from nesy_maniskill.eval.records import json_hash
from nesy_maniskill.eval.settings import thaw_settings
from nesy_maniskill.tasks.config import DEFAULT_CAMERA_SIZE, EnvConfig
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR

if TYPE_CHECKING:
    from nesy_maniskill.tasks.suite import TaskVariant

REQUIRED_KEYS = ("name", "tasks", "robots", "policies", "trials")
OPTIONAL_KEYS = (
    "description", "translator", "object_set", "num_objects", "goal_template",
    "seed_base", "max_actions", "workers", "videos", "suite", "task_variants",
    "realised_object_set", "sensor", "domain_randomization", "camera_size", "sensor_levels",
)
EXECUTION_KEYS = ("description", "workers", "videos")
"""Keys that change how a run is executed or described, not its results: not hashed."""


def config_hash_of(data: Mapping[str, Any]) -> str:
    """The config hash of a protocol in its dict form (:meth:`Protocol.to_dict`, or a run
    folder's saved ``protocol.yaml`` read back without validating it)."""
    return json_hash({k: v for k, v in data.items() if k not in EXECUTION_KEYS})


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
    realised_object_set: str | None = None
    """The set a run built for ``object_set`` (see :mod:`nesy_maniskill.eval.provenance`);
    hashed and stored only where it says more than ``object_set`` (i.e. for ``auto``)."""
    sensor: str = DEFAULT_SENSOR
    """The envs' sensor model (``ideal``, ``noisy``, ``stereo``; see ``nesy_maniskill.tasks.sensors``)."""
    domain_randomization: bool = False
    """Per-episode lighting and scene-camera pose jitter."""
    camera_size: int = DEFAULT_CAMERA_SIZE
    """The scene and wrist cameras' size in pixels (a harder sensor at fewer pixels)."""
    sensor_levels: tuple[SensorLevel, ...] = ()
    """Perception-quality levels every task runs at (empty: the one level above)."""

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
    def from_stored(cls, data: Any, source: str = "<stored protocol>") -> Protocol:
        """A run folder's protocol (:meth:`to_dict`, as ``protocol.yaml`` and the store keep it)
        read back: its settings are the resolved ones it ran with, taken as stored, and its
        names are not checked against this code's registries (see :class:`FieldReader`), so
        that it rebuilds the jobs, and the spec hashes, of the episodes it ran."""
        return cls.from_dict(data, source=source, stored=True)

    @classmethod
    def from_dict(
        cls, data: Any, base_dir: str | Path | None = None, source: str = "<protocol>", stored: bool = False
    ) -> Protocol:
        """Validate a protocol mapping; ``base_dir`` anchors relative policy config paths;
        ``stored``: see :meth:`from_stored`."""
        read = FieldReader(Path(base_dir) if base_dir is not None else None, source, stored)
        if not isinstance(data, Mapping):
            raise read.error(f"a protocol must be a mapping of keys, got {type(data).__name__}")
        missing = [k for k in REQUIRED_KEYS if k not in data]
        if missing:
            raise read.error(f"missing required key(s) {missing}")
        unknown = sorted(set(data) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
        if unknown:
            raise read.error(f"unknown key(s) {unknown}; valid keys: {[*REQUIRED_KEYS, *OPTIONAL_KEYS]}")
        name = data["name"]
        if not isinstance(name, str) or not name.strip() or "/" in name:
            raise read.error(f"name must be a non-empty string without '/', got {name!r}")
        suite = read.task_suite(data.get("suite"), data.get("task_variants"))
        tasks = read.names("tasks", data["tasks"], suite.names)
        robots = read.names("robots", data["robots"], valid_robots)
        policies = read.policies(data["policies"])
        object_set = read.known("object_set", data.get("object_set", "auto"), valid_object_sets)
        protocol = cls(
            name=name,
            description=str(data.get("description") or ""),
            tasks=tasks,
            robots=robots,
            policies=policies,
            trials=read.integer("trials", data["trials"], minimum=1),
            translator=read.translator(data.get("translator", "geometric")),
            object_set=object_set,
            num_objects=read.num_objects(data.get("num_objects")),
            goal_template=read.goal_template(data.get("goal_template")),
            seed_base=read.integer("seed_base", data.get("seed_base", 0), minimum=0),
            max_actions=read.integer("max_actions", data.get("max_actions", 20), minimum=1),
            workers=read.integer("workers", data.get("workers", 1), minimum=0),
            videos=(),
            variants=tuple(v for v in map(suite.get, tasks) if not v.is_builtin),
            realised_object_set=(
                read.choice("realised_object_set", data["realised_object_set"],
                            ("ycb", "primitive") if object_set == "auto" else (object_set,))
                if "realised_object_set" in data else None
            ),
            sensor=read.known("sensor", data.get("sensor", DEFAULT_SENSOR), valid_sensors),
            domain_randomization=read.flag("domain_randomization", data.get("domain_randomization", False)),
            camera_size=read.camera_size(data.get("camera_size", DEFAULT_CAMERA_SIZE)),
            sensor_levels=read.sensor_levels(data["sensor_levels"]) if "sensor_levels" in data else (),
        )
        both = [k for k in LEVEL_KEYS if k in data]
        if protocol.sensor_levels and both:
            raise read.error(f"sensor_levels sets the sensor per level: drop the protocol-wide key(s) {both}")
        labels = protocol.labels()
        videos = read.videos(data.get("videos") or [], tasks, robots, labels)
        return replace(protocol, videos=videos)

    # ------------------------------------------------------------------ contents
    def seeds(self) -> list[int]:
        """The seeds every policy runs in every cell (paired across policies)."""
        return [self.seed_base + t for t in range(self.trials)]

    def levels(self) -> tuple[SensorLevel | None, ...]:
        """The sensor levels tasks run at; ``(None,)``: the protocol-wide sensor only."""
        return self.sensor_levels or (None,)

    def task_names(self) -> list[str]:
        """The task names results are stored under: ``<task>@<level>`` with sensor levels."""
        return [task if level is None else level_task(task, level.name)
                for level in self.levels() for task in self.tasks]

    def jobs(self) -> list[Job]:
        """All episodes, cell by cell (level, task, robot), trial by trial, policy by policy.

        Trial-major order inside a cell means an interrupted run still holds complete
        pairs of policies on its first seeds.
        """
        out = []
        for level in self.levels():
            out.extend(self._level_jobs(level))
        return out

    def _level_jobs(self, level: SensorLevel | None) -> list[Job]:
        out = []
        variants = {v.name: v for v in self.variants}
        for name in self.tasks:
            world = EnvConfig(
                task=name, object_set=self.realised_object_set or self.object_set, num_objects=self.num_objects,
                goal_template=self.goal_template, sensor=self.sensor,
                domain_randomization=self.domain_randomization, camera_size=self.camera_size,
            )
            variant = variants.get(name)
            if variant is not None:
                world = replace(
                    world, task=variant.env,
                    num_objects=variant.num_objects if variant.num_objects is not None else world.num_objects,
                    goal_template=variant.goal_template or world.goal_template,
                )
            task = name
            if level is not None:
                task, world = level_task(name, level.name), level.world(world)
            for robot in self.robots:
                env = replace(world, robot=robot)
                for trial, seed in enumerate(self.seeds()):
                    for entry in self.policies:
                        spec = EpisodeSpec(
                            task=task, env=env, policy=entry.name, seed=seed, translator=self.translator.name,
                            max_actions=self.max_actions, policy_config=entry.settings,
                            translator_config=self.translator.settings,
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
        registered tasks keep the config hash they had before variants existed; likewise
        ``realised_object_set`` where it equals ``object_set`` (a set named, not ``auto``),
        and ``sensor`` / ``domain_randomization`` / ``camera_size`` at their defaults (ideal,
        off, 224) and ``sensor_levels`` where there are none.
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
        if self.realised_object_set not in (None, self.object_set):
            out["realised_object_set"] = self.realised_object_set
        if self.sensor != DEFAULT_SENSOR:
            out["sensor"] = self.sensor
        if self.domain_randomization:
            out["domain_randomization"] = True
        if self.camera_size != DEFAULT_CAMERA_SIZE:
            out["camera_size"] = self.camera_size
        if self.sensor_levels:
            out["sensor_levels"] = {level.name: level.to_dict() for level in self.sensor_levels}
        return out

    def hashed_dict(self) -> dict[str, Any]:
        """What determines the results (everything but :data:`EXECUTION_KEYS`)."""
        return {k: v for k, v in self.to_dict().items() if k not in EXECUTION_KEYS}

    @property
    def config_hash(self) -> str:
        return config_hash_of(self.to_dict())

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
        """Fail before any episode runs if a translator cannot be built: the protocol's with
        its settings, and those baseline policies bring (``Policy.translator``, default
        settings, e.g. a missing checkpoint). They would otherwise fail every episode;
        building a translator is too slow for loading."""
        from nesy_maniskill.perception.registry import make_translator
        from nesy_maniskill.policies import policy_class

        wanted = {self.translator.name: thaw_settings(self.translator.settings)}
        for entry in self.policies:
            own = policy_class(entry.name).translator
            if own is not None and own not in wanted:
                wanted[own] = {}
        for name, settings in wanted.items():
            try:
                make_translator(name, **settings)
            except (ValueError, TypeError, OSError) as e:
                raise ProtocolError(f"protocol {self.name!r}: translator {name!r}: {e}") from None
