"""Task suites: named task variants on the registered envs, declared in YAML under ``tasks/``.

A *task variant* is one of the registered stacking envs with its scene settings fixed,
e.g. the paper's Complex Stack is Simple Stack with five objects and the goal
``On(A,B), On(C,D)``. Variants are data, not new env classes, because the envs already
take ``num_objects`` and ``goal_template``: a fourth env would duplicate the third.
Evaluation protocols name a suite file (``suite: tasks/stacking.yaml``) and then any of
its variants under ``tasks:``; the registered task names are always valid as they are.

YAML layout::

    name: stacking
    description: free text
    tasks:
      complex_stack:                 # the variant's name, as results and reports show it
        env: simple_stack            # a registered task (nesy_maniskill.tasks.TASKS)
        num_objects: 5               # optional: an int or [low, high] within 3-10
        goal_template: "On(A,B), On(C,D)"   # optional: default the env's own goal
        description: free text       # optional
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from nesy_maniskill.registration import TASKS
from nesy_maniskill.tasks.scenes import GoalTemplate, check_num_objects

VARIANT_KEYS = ("env", "num_objects", "goal_template", "description")


class TaskSuiteError(ValueError):
    """A task suite file or entry that cannot be used; the message says what and where."""


@dataclass(frozen=True)
class TaskVariant:
    """A registered task with fixed scene settings (``None``: the env's default)."""

    name: str
    env: str
    num_objects: int | tuple[int, int] | None = None
    goal_template: str | None = None
    description: str = field(default="", compare=False)
    """Free text for readers; not part of what determines results (not compared or hashed)."""

    @classmethod
    def builtin(cls, name: str) -> TaskVariant:
        """A registered task as a variant of itself, with the env's defaults."""
        if name not in TASKS:
            raise TaskSuiteError(f"unknown task {name!r}; valid choices: {list(TASKS)}")
        return cls(name=name, env=name)

    @property
    def is_builtin(self) -> bool:
        return self.env == self.name and self.num_objects is None and self.goal_template is None

    def to_dict(self) -> dict[str, Any]:
        """The result-determining settings, as a run folder's protocol stores them."""
        num = list(self.num_objects) if isinstance(self.num_objects, tuple) else self.num_objects
        return {"env": self.env, "num_objects": num, "goal_template": self.goal_template}


@dataclass(frozen=True)
class TaskSuite:
    """A named set of task variants; the registered tasks are implicitly part of every suite."""

    name: str
    variants: tuple[TaskVariant, ...]
    description: str = ""

    def names(self) -> list[str]:
        """Every task name the suite makes valid: the registered tasks, then its variants."""
        own = [v.name for v in self.variants]
        return [*[t for t in TASKS if t not in own], *own]

    def get(self, name: str) -> TaskVariant:
        for variant in self.variants:
            if variant.name == name:
                return variant
        if name in TASKS:
            return TaskVariant.builtin(name)
        raise TaskSuiteError(f"unknown task {name!r} in suite {self.name!r}; valid choices: {self.names()}")

    @classmethod
    def load(cls, path: str | Path) -> TaskSuite:
        path = Path(path)
        if not path.is_file():
            raise TaskSuiteError(f"task suite file not found: {path}")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as e:
            raise TaskSuiteError(f"malformed YAML in task suite {path}: {e}") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Any, source: str = "<task suite>") -> TaskSuite:
        def error(message: str) -> TaskSuiteError:
            return TaskSuiteError(f"{source}: {message}")

        if not isinstance(data, Mapping) or "name" not in data or "tasks" not in data:
            raise error("a task suite must be a mapping with 'name' and 'tasks'")
        unknown = sorted(set(data) - {"name", "description", "tasks"})
        if unknown:
            raise error(f"unknown key(s) {unknown}; valid keys: ['name', 'description', 'tasks']")
        tasks = data["tasks"]
        if not isinstance(tasks, Mapping) or not tasks:
            raise error(f"tasks must be a non-empty mapping of variant names to settings, got {tasks!r}")
        variants = tuple(variant_from_dict(str(name), entry, error) for name, entry in tasks.items())
        return cls(name=str(data["name"]), variants=variants, description=str(data.get("description") or ""))


def variant_from_dict(
    name: str, entry: Any, error: Callable[[str], Exception] = TaskSuiteError
) -> TaskVariant:
    """Validate one variant's settings; ``error`` turns a message into the exception to raise."""
    if not name.strip() or "/" in name:
        raise error(f"task name must be a non-empty string without '/', got {name!r}")
    if not isinstance(entry, Mapping) or "env" not in entry:
        raise error(f"task {name!r} must be a mapping with 'env' (one of {list(TASKS)}), got {entry!r}")
    unknown = sorted(set(entry) - set(VARIANT_KEYS))
    if unknown:
        raise error(f"task {name!r} has unknown key(s) {unknown}; valid keys: {list(VARIANT_KEYS)}")
    env = entry["env"]
    if env not in TASKS:
        raise error(f"task {name!r}: unknown env {env!r}; valid choices: {list(TASKS)}")
    if name in TASKS and name != env:
        raise error(f"task {name!r} is a registered task's name and cannot run on the env {env!r}")
    num = entry.get("num_objects")
    goal = entry.get("goal_template")
    try:
        if num is not None:
            lo, hi = check_num_objects(num)
            num = lo if isinstance(num, int) else (lo, hi)
        if goal is not None:
            if not isinstance(goal, str):
                raise ValueError(f"goal_template must be a string such as 'On(A,B), On(C,D)', got {goal!r}")
            template = GoalTemplate.parse(goal)
            most = num if isinstance(num, int) else (num[1] if num else None)
            if most is not None and len(template.variables) > most:
                raise ValueError(f"goal {goal!r} needs {len(template.variables)} objects, num_objects allows {most}")
    except ValueError as e:
        raise error(f"task {name!r}: {e}") from None
    return TaskVariant(name=name, env=env, num_objects=num, goal_template=goal,
                       description=str(entry.get("description") or ""))
