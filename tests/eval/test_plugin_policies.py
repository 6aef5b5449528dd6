"""Policies from outside the project, run by the evaluator end to end on a one-episode
protocol: one registered with the decorator in this test module, one from an installed
distribution's entry point (in a spawned worker, which has only the entry point to go by).

Both stop at their first decision, so an episode costs one env build, one perception and
the final scoring; the reason they give (from their settings and the belief they saw) is
what shows in the stored decisions that the plug-in's own code ran in the loop.
"""

from __future__ import annotations

import sys

import pytest

from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.store import DB_NAME, EpisodeRow, ResultStore
from nesy_maniskill.policies import Decision, Policy, register_policy


@register_policy("test-stop-at-once")
class StopAtOnce(Policy):
    """Stops at the first decision and says why, with how many objects it was shown."""

    def __init__(self, reason: str = "nothing to do") -> None:
        self.reason = reason

    def reset(self, objects, goal, seed) -> None:
        self.objects = objects

    def act(self, belief, last=None) -> Decision:
        return Decision(None, f"{self.reason} ({len(belief.objects)} of {len(self.objects)} objects)")


INSTALLED_POLICY = '''
from nesy_maniskill.policies import Decision, Policy, register_policy


@register_policy("ep-stop")
class StopAtOnce(Policy):
    def __init__(self, reason: str = "nothing to do") -> None:
        self.reason = reason

    def reset(self, objects, goal, seed) -> None:
        self.objects = objects

    def act(self, belief, last=None) -> Decision:
        return Decision(None, f"{self.reason} ({len(belief.objects)} of {len(self.objects)} objects)")
'''


def _run_one(tmp_path, policy: dict, workers: int) -> EpisodeRow:
    protocol = Protocol.from_dict({
        "name": "plugin", "tasks": ["simple_stack"], "robots": ["panda"], "policies": [policy],
        "trials": 1, "object_set": "primitive", "num_objects": 3, "max_actions": 2,
    })
    outcome = evaluate(protocol, tmp_path / "run", workers=workers, progress=False, report=False)
    assert (outcome.ran, outcome.errors) == (1, 0)
    with ResultStore(tmp_path / "run" / DB_NAME) as store:
        (row,) = store.rows()
    assert row.error is None, row.error
    return row


@pytest.mark.slow
def test_a_decorated_policy_runs_in_the_evaluator(tmp_path):
    row = _run_one(tmp_path, {"name": "test-stop-at-once", "label": "stopper",
                              "settings": {"reason": "decorated"}}, workers=0)
    assert (row.policy, row.policy_name, row.actions) == ("stopper", "test-stop-at-once", 0)
    assert [(d["action"], d["reason"]) for d in row.decisions] == [(None, "decorated (3 of 3 objects)")]
    assert not row.success and row.failure.startswith("policy_stopped: decorated")


@pytest.mark.slow
def test_an_entry_point_policy_runs_in_a_spawned_worker(tmp_path, install_dist):
    install_dist("stoppkg", {"stoppkg/__init__.py": INSTALLED_POLICY},
                 {"nesy_maniskill.policies": {"ep-stop": "stoppkg:StopAtOnce"}})
    row = _run_one(tmp_path, {"name": "ep-stop", "settings": {"reason": "installed"}}, workers=1)
    assert (row.policy, row.policy_name, row.actions) == ("ep-stop", "ep-stop", 0)
    assert [(d["action"], d["reason"]) for d in row.decisions] == [(None, "installed (3 of 3 objects)")]
    assert "stoppkg" in sys.modules  # the parent loaded it too, to validate the protocol
