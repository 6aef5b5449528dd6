"""Placement benchmark: how far from the pose a skill commanded the object comes to rest.

A place or push reports where it aimed to leave the object (``SkillResult.moved``: the
commanded resting pose, known without the simulator); perception carries it between
views with the skill's execution covariance (:mod:`nesy_maniskill.perception.tracking`),
whose stds (``SkillConfig.place_std``, ``push_std``) come from here. The skills act on the
true poses (the oracle plan of :mod:`nesy_maniskill.jobs.bench.skills`), so what is
measured is execution alone: every successful place of the oracle's pick-and-place moves,
and per episode one push of an object that stands on the table, 6 cm towards the middle
of the table. After each the arm is parked and the scene waits 10 control steps; the
error is the true resting pose minus the commanded one, per axis (x, y, z, m) and in yaw
(degrees, boxes only, modulo their symmetry), given as RMS and 95th percentile of the
absolute error.

Run: ``python -m nesy_maniskill.jobs.bench.placement --seeds 10 --robots panda,ur5 --json out.json``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from nesy_maniskill.jobs.bench.skills import ROBOT_NAMES, TABLE_MIDDLE, TASK_NAMES, _csv
from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.skills.oracle import next_move, true_estimates
from nesy_maniskill.symbolic.actions import ActionKind, SymbolicAction
from nesy_maniskill.symbolic.stacks import Stacks

PUSH_DISTANCE = 0.06  # m, as the skills benchmark's nudge
SETTLE_STEPS = 10


@dataclass(frozen=True)
class Errors:
    """One kind of move's errors over a run: how many, RMS and p95 of |error| per axis
    (x, y, z in m; yaw in degrees over the boxes among them)."""

    count: int
    rms: tuple[float, float, float, float]
    p95: tuple[float, float, float, float]

    @classmethod
    def of(cls, errors: Sequence[tuple[float, float, float, float | None]]) -> Errors:
        e = np.array([[np.nan if v is None else v for v in row] for row in errors], dtype=np.float64).reshape(-1, 4)
        columns = [c[np.isfinite(c)] for c in e.T]
        rms = tuple(float(np.sqrt(np.mean(c**2))) if len(c) else float("nan") for c in columns)
        p95 = tuple(float(np.percentile(np.abs(c), 95)) if len(c) else float("nan") for c in columns)
        return cls(len(e), rms, p95)


def _error(env, commanded) -> tuple[float, float, float, float | None]:
    """The true resting pose of ``commanded``'s object minus ``commanded`` (the benchmark's truth)."""
    from nesy_maniskill.perception.estimate_scores import yaw_error_deg

    u = env.unwrapped
    truth = true_estimates(env)[commanded.name]
    dx, dy, dz = (float(t - c) for t, c in zip(truth.position, commanded.position, strict=True))
    box = u.object_specs[commanded.name].shape == "box"
    return dx, dy, dz, yaw_error_deg(commanded, truth.yaw, truth.size) if box else None


def run_episode(env, seed: int, max_moves: int) -> tuple[list, list]:
    """One oracle episode: the errors of its successful places, then of one push."""
    from nesy_maniskill.skills.library import SkillLibrary  # ManiSkill: not for --help

    env.reset(seed=seed)
    u = env.unwrapped
    lib = SkillLibrary(env, seed=seed)  # the planner's streams: repeatable runs
    places, pushes = [], []
    for _ in range(max_moves):
        move = next_move(u.symbolic_state(), u.goal)
        if move is None:
            break
        obj, dest = move
        if not lib.execute(SymbolicAction(ActionKind.PICK, (obj,)), true_estimates(env)).outcome.success:
            break
        result = lib.execute(SymbolicAction(ActionKind.PLACE, (obj, dest)), true_estimates(env))
        if not result.outcome.success:
            break
        lib.driver.wait(SETTLE_STEPS)
        places.append(_error(env, result.moved.resting))
    est, stacks = true_estimates(env), Stacks.of(u.symbolic_state())
    free = [n for n in u.object_names if n not in stacks.below and stacks.top_of(n) is None]
    if free:
        obj = free[0]
        d = np.asarray(TABLE_MIDDLE) - np.asarray(est[obj].position[:2])
        result = lib.push(obj, est[obj], d / max(1e-6, float(np.linalg.norm(d))), PUSH_DISTANCE, est)
        if result.outcome.success:
            lib.driver.wait(SETTLE_STEPS)
            pushes.append(_error(env, result.moved.resting))
    return places, pushes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nesy-maniskill bench placement", description=plain(__doc__.split("\n\n")[0]))
    parser.add_argument("--seeds", type=int, default=10, help="episodes per task and robot (default 10)")
    parser.add_argument("--robots", default="panda,ur5", type=lambda s: _csv(s, ROBOT_NAMES, "robot"))
    parser.add_argument("--tasks", default=",".join(TASK_NAMES), type=lambda s: _csv(s, TASK_NAMES, "task"))
    parser.add_argument("--object-set", default="auto", choices=("ycb", "primitive", "auto"))
    parser.add_argument("--max-moves", type=int, default=8, help="pick-and-place moves per episode")
    parser.add_argument("--json", metavar="PATH", help="write the errors as JSON")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")

    from nesy_maniskill.tasks.config import EnvConfig, make_env

    places, pushes = [], []
    for robot in args.robots:
        for task in args.tasks:
            env = make_env(EnvConfig(task=task, robot=robot, object_set=args.object_set),
                           obs_mode="none", control_mode="pd_joint_pos", sim_backend="cpu", render_mode=None)
            for seed in range(args.seeds):
                pl, pu = run_episode(env, seed, args.max_moves)
                places += pl
                pushes += pu
            env.close()
    summary = {"place": Errors.of(places), "push": Errors.of(pushes)}
    for kind, e in summary.items():
        print(f"{kind:<6} n={e.count:<4} rms x y z {e.rms[0] * 1000:.1f} {e.rms[1] * 1000:.1f} {e.rms[2] * 1000:.1f} mm, "
              f"yaw {e.rms[3]:.1f} deg; p95 {e.p95[0] * 1000:.1f} {e.p95[1] * 1000:.1f} {e.p95[2] * 1000:.1f} mm, {e.p95[3]:.1f} deg")
    if args.json:
        payload = {**{k: asdict(e) for k, e in summary.items()}, "seeds": args.seeds, "robots": args.robots,
                   "tasks": args.tasks, "object_set": args.object_set}
        with open(args.json, "w") as f:
            json.dump(payload, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
