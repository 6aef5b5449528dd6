"""``nesy-maniskill bench tasks``: reset and step times per task on this machine.

Rendering dominates on CPU, so steps are timed twice: with ``obs_mode="none"`` (physics
and control only, what skills pay) and with the scene camera's RGB + depth +
segmentation (what an image-based policy would pay per step).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.registration import TASKS


def _time_task(task: str, robot: str, obs_mode: str, resets: int, steps: int, object_set: str) -> dict:
    from nesy_maniskill.tasks.config import EnvConfig, make_env

    t0 = time.perf_counter()
    env = make_env(EnvConfig(task=task, robot=robot, object_set=object_set), obs_mode=obs_mode)
    make_s = time.perf_counter() - t0
    reset_ms, step_ms = [], []
    for seed in range(resets):
        t0 = time.perf_counter()
        env.reset(seed=seed)
        reset_ms.append((time.perf_counter() - t0) * 1e3)
        for _ in range(steps):
            t0 = time.perf_counter()
            env.step(None)
            step_ms.append((time.perf_counter() - t0) * 1e3)
    objects = env.unwrapped.object_set
    env.close()
    return {
        "task": task, "robot": robot, "obs_mode": obs_mode, "object_set": objects, "make_s": make_s,
        "reset_ms": float(np.median(reset_ms)), "step_ms": float(np.median(step_ms)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nesy-maniskill bench tasks", description=plain(__doc__.splitlines()[0]))
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--robots", default="panda,ur5")
    parser.add_argument("--obs-modes", default="none,rgb+depth+segmentation")
    parser.add_argument("--resets", type=int, default=5)
    parser.add_argument("--steps", type=int, default=20, help="steps timed after each reset")
    parser.add_argument("--object-set", default="auto", choices=["auto", "ycb", "primitive"])
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    tasks = args.tasks.split(",")
    for t in tasks:
        if t not in TASKS:
            parser.error(f"unknown task {t!r}; valid choices: {list(TASKS)}")
    rows = [
        _time_task(t, r, m, args.resets, args.steps, args.object_set)
        for t in tasks for r in args.robots.split(",") for m in args.obs_modes.split(",")
    ]
    print(f"{'task':<13}{'robot':<7}{'obs_mode':<24}{'objects':<10}{'make s':>8}{'reset ms':>10}{'step ms':>9}")
    for row in rows:
        print(f"{row['task']:<13}{row['robot']:<7}{row['obs_mode']:<24}{row['object_set']:<10}"
              f"{row['make_s']:>8.1f}{row['reset_ms']:>10.1f}{row['step_ms']:>9.1f}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows}, indent=2))
    return 0
