"""The tasks' gymnasium ids, registered on ``import nesy_maniskill`` without importing ManiSkill.

Importing ManiSkill pulls in torch, SAPIEN and every ManiSkill task (seconds), which
``nesy-maniskill --help`` and a protocol's validation do not need. So the package only
tells gymnasium about the ids (this module imports nothing but gymnasium); the first
``gym.make`` of one of them imports :mod:`nesy_maniskill.tasks.stacking`, which registers the
tasks and the ``ur5`` agent with ManiSkill (its ``register_env`` replaces these specs with
its own), and builds the env through ManiSkill exactly as a ManiSkill id would be.
Code that needs ManiSkill's own registries (``REGISTERED_ENVS``, or the ``ur5`` agent in
a ManiSkill task) imports :mod:`nesy_maniskill.tasks.stacking` first.
"""

from __future__ import annotations

from functools import partial
from typing import Any

TASKS: dict[str, str] = {
    "simple_stack": "NeSySimpleStack-v1",
    "deep_stack": "NeSyDeepStack-v1",
    "clear_stack": "NeSyClearStack-v1",
}
"""Short task names (used by the CLI, benchmarks and protocols) -> registered env ids."""

MAX_EPISODE_STEPS = 5000
"""Skills take a few hundred control steps each; episodes hold a dozen actions or more."""


def env_id(task: str) -> str:
    """The registered env id of a short task name, with a clear error for unknown names."""
    try:
        return TASKS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; valid choices: {list(TASKS)}") from None


def _make(uid: str, **kwargs: Any) -> Any:
    from mani_skill.utils.registration import make

    import nesy_maniskill.tasks.stacking  # noqa: F401  (registers the tasks and robots with ManiSkill)

    return make(uid, **kwargs)


def _is_lazy(spec: Any) -> bool:
    return isinstance(spec.entry_point, partial) and spec.entry_point.func is _make


def register_lazily() -> None:
    """Register every task id not registered yet with a spec that imports the tasks on make
    (the same spec ManiSkill's ``register_env`` writes, but for the entry point)."""
    from gymnasium.envs.registration import WrapperSpec, register, registry

    for uid in TASKS.values():
        if uid in registry:
            continue
        register(
            uid,
            entry_point=partial(_make, uid),
            max_episode_steps=MAX_EPISODE_STEPS,
            disable_env_checker=True,
            additional_wrappers=(
                WrapperSpec(
                    "MSTimeLimit",
                    entry_point="mani_skill.utils.registration:TimeLimitWrapper",
                    kwargs={"max_episode_steps": MAX_EPISODE_STEPS},
                ),
            ),
        )


def unregister_lazy() -> None:
    """Drop the lazy specs, so that ManiSkill's ``register_env`` registers the real ones
    without gymnasium warning about an overridden id (called by the tasks module)."""
    from gymnasium.envs.registration import registry

    for uid in TASKS.values():
        if uid in registry and _is_lazy(registry[uid]):
            del registry[uid]
