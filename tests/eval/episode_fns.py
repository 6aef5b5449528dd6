"""Episode functions for testing the evaluator's storage, resume and crash handling.

They stand in for the runner only where the simulator is beside the point: results are
a deterministic function of the spec, so tests know what the store and the report must
hold. Spawned workers import this module by name (it lies on ``sys.path`` under pytest).
"""

from __future__ import annotations

import os
import time

import numpy as np

from nesy_maniskill.eval.episode import (
    DecisionRecord,
    EpisodeRequest,
    EpisodeResult,
    EpisodeSpec,
    Verdict,
)
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.symbolic.atoms import On, ProbabilisticSymbolicState, SymbolicState

OBJECTS = ("a", "b", "c")


def make_protocol(**overrides) -> Protocol:
    """A small protocol: 2 tasks x 2 robots x 2 policies x 3 trials = 24 episodes."""
    data = {
        "name": "unit",
        "tasks": ["simple_stack", "clear_stack"],
        "robots": ["panda", "ur5"],
        "policies": ["nesy", "symbolic-threshold"],
        "trials": 3,
        "object_set": "primitive",
        "max_actions": 6,
        **overrides,
    }
    return Protocol.from_dict(data)


TRUTH = SymbolicState.from_atoms(OBJECTS, [On("a", "b")])


def expected_success(spec: EpisodeSpec) -> bool:
    return (spec.seed + len(spec.policy)) % 3 != 0


def expected_actions(spec: EpisodeSpec) -> int:
    return 2 + spec.seed % 3 + (spec.policy == "nesy")


def expected_verdict(spec: EpisodeSpec) -> Verdict:
    """Success at the end, or a failure: nesy's with its tower not at rest after the goal
    had held once, the others' with a goal atom false that never held."""
    if expected_success(spec):
        return Verdict(2, 2, True, True, success_once=True, success_at_end=True)
    if spec.policy == "nesy":
        return Verdict(2, 2, False, True, success_once=True, success_at_end=False)
    return Verdict(1, 2, True, True, success_once=False, success_at_end=False)


def scripted(request: EpisodeRequest, cache: dict) -> EpisodeResult:
    """A result fixed by the spec; the cache counts env builds per (task, robot), as the
    runner's cache would reuse one env per cell."""
    spec = request.spec
    if cache.get("cell") != (spec.task, spec.robot):
        cache["cell"] = (spec.task, spec.robot)
        cache["builds"] = cache.get("builds", 0) + 1
    n = expected_actions(spec)
    belief = ProbabilisticSymbolicState.from_state(TRUTH, p_true=0.8, p_false=0.1 + 0.05 * (spec.seed % 2))
    decisions = tuple(
        DecisionRecord(
            action=f"pick(o{i})", reason="plan", plan_ms=1.0 + i + spec.seed, uncertainty=0.4 / (i + 1),
            outcome="ok", info={"belief": belief, "truth": TRUTH, "pid": os.getpid(),
                                "builds": cache["builds"], "array": np.arange(2)},
        )
        for i in range(n)
    )
    return EpisodeResult(
        spec=spec, success=expected_success(spec), actions=n, info_actions=int(spec.policy == "nesy"),
        plan_ms=tuple(d.plan_ms for d in decisions), perception_ms=(5.0,) * (n + 1), wall_s=0.01,
        failure=None if expected_success(spec) else "budget", decisions=decisions,
        verdict=expected_verdict(spec),
    )


def crash_on_seed_1(request: EpisodeRequest, cache: dict) -> EpisodeResult:
    spec = request.spec
    if spec.seed == 1 and spec.policy == "nesy":
        raise RuntimeError(f"scripted crash in {spec.task}/{spec.robot}")
    return scripted(request, cache)


def crash_or_die(request: EpisodeRequest, cache: dict) -> EpisodeResult:
    """Raises on one job and kills its worker process on another."""
    spec = request.spec
    if spec.seed == 1 and spec.policy == "nesy" and spec.robot == "panda":
        raise RuntimeError("scripted crash")
    if spec.seed == 2 and spec.policy == "nesy" and spec.robot == "ur5":
        os._exit(3)
    time.sleep(0.05)
    return scripted(request, cache)


def exit_on_call(k: int):
    """An episode function that kills the whole process (like ``kill -9``) on its k-th call."""

    def fn(request: EpisodeRequest, cache: dict) -> EpisodeResult:
        cache["calls"] = cache.get("calls", 0) + 1
        if cache["calls"] == k:
            os._exit(9)
        return scripted(request, cache)

    return fn


def interrupt_on_call(k: int):
    """An episode function that raises KeyboardInterrupt (Ctrl-C) on its k-th call."""

    def fn(request: EpisodeRequest, cache: dict) -> EpisodeResult:
        cache["calls"] = cache.get("calls", 0) + 1
        if cache["calls"] == k:
            raise KeyboardInterrupt
        return scripted(request, cache)

    return fn


def wrong_type(request: EpisodeRequest, cache: dict) -> dict:
    return {"success": True}


def note_video_dir(request: EpisodeRequest, cache: dict) -> EpisodeResult:
    """Creates the folder it is asked to record into, as a recording runner would."""
    if request.video_dir is not None:
        request.video_dir.mkdir(parents=True)
    return scripted(request, cache)



MARKS = "NESY_TEST_MARKS"
"""A folder where :func:`scripted_marking` leaves a mark as each episode starts."""


def scripted_marking(request: EpisodeRequest, cache: dict) -> EpisodeResult:
    """:func:`scripted`, leaving the mark ``<task>-<robot>-<policy>-<seed>-<pid>`` in the
    folder ``$NESY_TEST_MARKS`` when it starts and then taking half a second, so a test
    can kill the process while it is inside this very episode."""
    spec = request.spec
    if os.environ.get(MARKS):
        name = f"{spec.task}-{spec.robot}-{spec.policy}-{spec.seed}-{os.getpid()}"
        open(os.path.join(os.environ[MARKS], name), "w").close()
    time.sleep(0.5)
    return scripted(request, cache)


def stored_protocol(policies: list, **keys) -> Protocol:
    """A protocol as a run folder stores it, read back as the report reads it
    (:meth:`Protocol.from_stored`): one task, robot and trial unless ``keys`` say otherwise,
    the hand-written policy entries taken as stored."""
    data = {"name": "stored", "tasks": ["simple_stack"], "robots": ["panda"], "trials": 1, "policies": policies}
    return Protocol.from_stored({**data, **keys})
