"""An episode's identity in the results store: the hash of its :class:`EpisodeSpec`.

A stored episode's result depends only on its spec (task, robot, policy and its settings,
seed, translator, objects, goal, budget, sensor, ...), not on which protocol asked for
it. Keying rows by the spec's hash rather than by the whole protocol's config hash lets
one run folder outlive a protocol change: adding a policy runs only that policy's
episodes, re-tuning one policy reruns only its own, and every other row still counts.

The hash is taken over the spec's JSON form (:func:`spec_to_json`, as the store keeps it
in its ``spec`` column), canonically serialised, so a row's hash can always be
re-derived from what is stored. A field that :class:`EpisodeSpec` gained after a row
was written takes its dataclass default there (:func:`stored_spec_hash`): a new field's
default is, by the way fields are added, what the code ran before the field existed. A
changed default does not touch old rows, since every row stores every field it had.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from nesy_maniskill.eval.episode import EpisodeSpec
from nesy_maniskill.eval.protocol import Job
from nesy_maniskill.eval.records import json_hash, to_jsonable
from nesy_maniskill.eval.settings import thaw_settings
from nesy_maniskill.tasks.config import EnvConfig

STORED_FIELDS = (
    "task", "robot", "policy", "seed", "translator", "object_set", "num_objects", "goal_template",
    "max_actions", "policy_config", "translator_config", "env_task", "sensor", "domain_randomization",
    "camera_size",
)
"""A spec's keys in its stored JSON form, in order: the spec's own fields with its world
(:class:`~nesy_maniskill.tasks.config.EnvConfig`) flattened into them, as stores have held
them since before specs held an ``EnvConfig``; ``env_task`` is the world's registered task
where ``task`` names a variant or a level of it, else ``None``."""
_OPTIONAL = ("wrist_camera_size",)
"""World fields stored and hashed only where set (not ``None``): no stored run set them, so
every stored spec keeps its hash."""

SCHEME = {"version": 1, "fields": list(STORED_FIELDS)}
"""What :func:`stored_spec_hash` depends on besides a stored spec: a store whose cached
hashes were taken under another scheme (a field added since) recomputes them."""

JobKey = tuple[str, str, str, int]
"""A job's key in a protocol: (task, robot, policy label, seed)."""


def spec_to_json(spec: EpisodeSpec) -> dict[str, Any]:
    """The spec as JSON data: every stored field, the settings as (nested) mappings again."""
    world = spec.env
    out = to_jsonable({
        "task": spec.task, "robot": world.robot, "policy": spec.policy, "seed": spec.seed,
        "translator": spec.translator, "object_set": world.object_set, "num_objects": world.num_objects,
        "goal_template": world.goal_template, "max_actions": spec.max_actions,
        "policy_config": thaw_settings(spec.policy_config),
        "translator_config": thaw_settings(spec.translator_config),
        "env_task": None if world.task == spec.task else world.task, "sensor": world.sensor,
        "domain_randomization": world.domain_randomization, "camera_size": world.camera_size,
    })
    out.update((k, getattr(world, k)) for k in _OPTIONAL if getattr(world, k) is not None)
    return out


_REQUIRED = ("task", "robot", "policy", "seed")
_DEFAULTS = {
    k: v for k, v in spec_to_json(EpisodeSpec(task="", env=EnvConfig(task=""), policy="", seed=0)).items()
    if k not in _REQUIRED
}
"""The JSON form of every field that has a default, for stored specs written before it."""


def stored_spec_hash(stored: Mapping[str, Any]) -> str:
    """The hash of a spec in its stored JSON form; fields it lacks take their defaults.

    Keys that are no longer fields of a stored spec are left out: the code can no
    longer run them otherwise, so they cannot tell two episodes apart any more."""
    missing = [k for k in _REQUIRED if k not in stored]
    if missing:
        raise ValueError(f"a stored episode spec lacks the field(s) {missing}: {dict(stored)!r}")
    data = {k: stored[k] if k in stored else _DEFAULTS[k] for k in STORED_FIELDS}
    data.update((k, stored[k]) for k in _OPTIONAL if stored.get(k) is not None)
    return json_hash(data)


def spec_hash(spec: EpisodeSpec) -> str:
    """The spec's hash (16 hex digits, like a protocol's config hash)."""
    return stored_spec_hash(spec_to_json(spec))


def job_hashes(jobs: Iterable[Job]) -> dict[JobKey, str]:
    """Each job's key -> its spec's hash: what a protocol counts in a store."""
    return {job.key: spec_hash(job.spec) for job in jobs}
