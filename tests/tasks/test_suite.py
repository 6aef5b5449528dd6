"""Task suites: the shipped suite's variants build and reset, and bad suites are refused."""

from pathlib import Path

import gymnasium as gym
import pytest
import yaml

import nesy_maniskill  # noqa: F401
from nesy_maniskill.tasks import TASKS
from nesy_maniskill.tasks.suite import TaskSuite, TaskSuiteError, TaskVariant

SHIPPED = Path(__file__).resolve().parents[2] / "tasks" / "stacking.yaml"


def test_builtin_names_stay_valid_and_variants_resolve():
    suite = TaskSuite.load(SHIPPED)
    assert suite.names()[:3] == list(TASKS)
    assert suite.get("deep_stack") == TaskVariant.builtin("deep_stack") and suite.get("deep_stack").is_builtin
    complex_stack = suite.get("complex_stack")
    assert (complex_stack.env, complex_stack.num_objects, complex_stack.goal_template) == (
        "simple_stack", 5, "On(A,B), On(C,D)")
    assert not complex_stack.is_builtin
    with pytest.raises(TaskSuiteError, match=r"unknown task 'tower' in suite 'stacking'; valid choices: \['simple_stack'"):
        suite.get("tower")


@pytest.mark.parametrize("name", [v.name for v in TaskSuite.load(SHIPPED).variants])
def test_each_shipped_variant_resets_with_its_settings(name):
    variant = TaskSuite.load(SHIPPED).get(name)
    env = gym.make(TASKS[variant.env], obs_mode="none", object_set="primitive",
                   num_objects=variant.num_objects, goal_template=variant.goal_template)
    env.reset(seed=3)
    base = env.unwrapped
    lo, hi = base.num_objects_range
    assert lo <= len(base.layout.objects) <= hi
    if variant.num_objects is not None:
        expected = variant.num_objects if isinstance(variant.num_objects, tuple) else (variant.num_objects,) * 2
        assert (lo, hi) == expected
    if variant.goal_template is not None:
        assert len(base.goal) == variant.goal_template.count("(")
    assert not base.symbolic_state().holds(base.goal)
    env.close()


def test_bad_suites_name_the_problem(tmp_path):
    with pytest.raises(TaskSuiteError, match="task suite file not found"):
        TaskSuite.load(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: s\ntasks: {a: [\n")
    with pytest.raises(TaskSuiteError, match="malformed YAML"):
        TaskSuite.load(bad)
    bad.write_text(yaml.safe_dump({"name": "s", "tasks": {}}))
    with pytest.raises(TaskSuiteError, match="tasks must be a non-empty mapping"):
        TaskSuite.load(bad)
    bad.write_text(yaml.safe_dump({"name": "s", "tasks": {"a": {"env": "deep_stack", "num_objects": 11}}}))
    with pytest.raises(TaskSuiteError, match=r"task 'a': num_objects=11 is outside the valid range"):
        TaskSuite.load(bad)
    bad.write_text(yaml.safe_dump({"name": "s", "tasks": {"a": {"env": "deep_stack", "goal_template": "LeftOf(A,B)"}}}))
    with pytest.raises(TaskSuiteError, match="task 'a': .*On and Clear only"):
        TaskSuite.load(bad)
    bad.write_text(yaml.safe_dump({"name": "s", "suite": 1, "tasks": {"a": {"env": "deep_stack"}}}))
    with pytest.raises(TaskSuiteError, match=r"unknown key\(s\) \['suite'\]"):
        TaskSuite.load(bad)
