"""``generate-data --demos``: the scripted oracle's demonstrations for the ``end-to-end`` policy.

The paper's neural end-to-end baseline ("ResNet + LSTM imitation") learns to map images
to skill calls by imitating an expert. Our expert is the skills benchmark's scripted
oracle executor (:mod:`nesy_maniskill.skills.oracle`): the next move is recomputed from
the *true* symbolic state after every call and the skills run on the *true* estimates.
Ground truth is allowed here because it only makes labels; nothing of it is stored as a
network input.

An episode is one reset of a stacking task (``simple_stack``, ``deep_stack``,
``clear_stack`` in turn) on the ``noisy`` sensor with domain randomization and YCB
objects. At every decision we store what the policy will see at run time, the scene
camera's RGB as the sensor delivers it (resized to ``image_size``: 128 px, the resolution the shipped ``learned-rgbd``
backbone was trained at, and a quarter of the 224-px cost per image on this CPU), the
outcome of the previous call (what the runner hands every policy) and the oracle's
action as catalogue identities: kind (pick / place / stop), object, target (an identity
or the table). Per episode: its catalogue identities in ``object_names`` order and the
goal in identities. Depth is not stored: the network reads RGB only (its backbone's input).

Decisions follow the benchmark's executor: with an empty hand the oracle names the next
move and the decision is ``pick(x)``; holding x the decision is ``place(x, dest)``, or
``place(x, table)`` after a failed place (the benchmark's recovery); ``stop`` when the goal holds.
Data are HDF5 shards of ``shard_size`` episodes with a manifest, resumable like the scene
data set (:mod:`nesy_maniskill.perception.learned.dataset`): finished shards are kept,
and rerunning with another ``--episodes`` grows or cuts the set (episode i depends on
the seed and i alone).

What a demo set holds and how its actions are coded is
:mod:`nesy_maniskill.policies.end_to_end.demos` (shared with the policy and its
training); this module records it.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from nesy_maniskill.errors import UserError
from nesy_maniskill.jobs.bench.skills import ROBOT_NAMES
from nesy_maniskill.policies.end_to_end.demos import (
    FORMAT,
    KINDS,
    MANIFEST,
    MODEL_IDS,
    NONE,
    VERSION,
    DemoConfig,
    action_codes,
    goal_codes,
    image_input,
    outcome_codes,
    read_manifest,
    shard_name,
    shard_range,
)
from nesy_maniskill.skills.oracle import next_move, true_estimates
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.tasks.capture import SCENE_CAMERA
from nesy_maniskill.tasks.scenes import MAX_OBJECTS


@dataclass
class DemoEpisode:
    """One demonstration: per-episode fields, then one row per decision."""

    index: int
    task: str
    reset_seed: int
    models: np.ndarray  # (n,) catalogue indices in object_names order
    goal: np.ndarray  # (MAX_GOAL_ATOMS, 3)
    images: list[np.ndarray] = field(default_factory=list)
    actions: list[tuple[int, int, int]] = field(default_factory=list)
    previous: list[tuple[int, int, int, int]] = field(default_factory=list)
    success: bool = False
    seconds: float = 0.0


def record_episode(env: Any, config: DemoConfig, index: int) -> DemoEpisode:
    """Run the oracle executor on episode ``index`` and record every decision."""
    from nesy_maniskill.skills import SkillLibrary

    seed = config.reset_seed(index)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    u = env.unwrapped
    ids = {n: MODEL_IDS.index(s.model_id) for n, s in zip(u.object_names, u.catalogue(), strict=True)}
    ep = DemoEpisode(index, config.task_of(index), seed, np.array([ids[n] for n in u.object_names], np.int16),
                     goal_codes(u.goal, ids))
    lib = SkillLibrary(env, robot=config.robot, seed=seed)  # the planner's streams: repeatable
    last: ActionOutcome | None = None
    dest: str | None = None
    failures = 0
    for _ in range(config.max_decisions):
        held = lib.held
        if held is None:
            move = next_move(u.symbolic_state(), u.goal)
            action = None if move is None else SymbolicAction(ActionKind.PICK, (move[0],))
            dest = None if move is None else move[1]
        else:
            action = SymbolicAction(ActionKind.PLACE, (held.name, dest or TABLE))
        rgb = u.capture((SCENE_CAMERA,))[SCENE_CAMERA].rgb
        ep.images.append(image_input(rgb, config.image_size))
        ep.actions.append(action_codes(action, ids))
        ep.previous.append(outcome_codes(last, ids))
        if action is None:
            break
        last = lib.execute(action, true_estimates(env)).outcome
        if not last.success:
            failures += 1
            dest = TABLE  # a failed place puts the object down anywhere next
            if failures >= config.max_failures:
                break
    ep.success = bool(lib.settle_and_evaluate()["success"][0])
    ep.seconds = time.perf_counter() - t0
    return ep


def make_env(config: DemoConfig, task: str) -> Any:
    """The env of ``task`` as the runner builds it for a sensor-only episode."""
    from nesy_maniskill.skills import SkillLibrary
    from nesy_maniskill.tasks.config import make_env as make_world

    return make_world(config.world(task), obs_mode="none", render_mode="rgb_array",
                      control_mode=SkillLibrary.CONTROL_MODE)


def write_shard(path: Path, episodes: Sequence[DemoEpisode], config: DemoConfig, k: int) -> None:
    """Write ``episodes`` atomically: per-episode arrays (``ep_*``) and per-decision rows."""
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.partial")
    lengths = np.array([len(e.actions) for e in episodes], dtype=np.int32)
    with h5py.File(tmp, "w") as f:
        f.attrs.update(format=FORMAT, version=VERSION, shard=k, count=len(episodes),
                       config=json.dumps(config.to_dict(), sort_keys=True))
        models = np.full((len(episodes), MAX_OBJECTS), NONE, dtype=np.int16)
        for i, e in enumerate(episodes):
            models[i, : len(e.models)] = e.models
        f["ep_index"] = np.array([e.index for e in episodes], dtype=np.int64)
        f["ep_task"] = np.array([e.task for e in episodes], dtype="S16")
        f["ep_reset_seed"] = np.array([e.reset_seed for e in episodes], dtype=np.int64)
        f["ep_models"] = models
        f["ep_goal"] = np.stack([e.goal for e in episodes])
        f["ep_success"] = np.array([e.success for e in episodes])
        f["ep_seconds"] = np.array([e.seconds for e in episodes], dtype=np.float32)
        f["ep_start"] = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int32)
        f["ep_length"] = lengths
        f.create_dataset("rgb", data=np.stack([im for e in episodes for im in e.images]),
                         compression="gzip", compression_opts=4,
                         chunks=(1, config.image_size, config.image_size, 3))
        f["action"] = np.array([a for e in episodes for a in e.actions], dtype=np.int16)
        f["previous"] = np.array([p for e in episodes for p in e.previous], dtype=np.int16)
    os.replace(tmp, path)


def shard_is_complete(path: Path, config: DemoConfig, k: int) -> bool:
    """A finished shard of this very config (a different or broken file is not)."""
    if not path.is_file():
        return False
    try:
        with h5py.File(path, "r") as f:
            stored = DemoConfig.from_dict(json.loads(f.attrs["config"]))
            same = stored.identity() == config.identity()
            count = int(f.attrs["count"])
    except (OSError, KeyError, ValueError, TypeError):
        return False
    return same and count == len(shard_range(config, k))


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def _manifest(config: DemoConfig, complete: bool, stats: dict | None = None) -> dict:
    return {
        "format": FORMAT, "version": VERSION, "complete": complete, "config": config.to_dict(),
        "model_ids": list(MODEL_IDS), "kinds": list(KINDS),
        "shards": [shard_name(k) for k in range(config.num_shards)], "stats": stats or {},
    }


def generate_demos(config: DemoConfig, out: str | Path, progress: bool = True) -> dict[str, Any]:
    """Render every missing shard of ``config`` into ``out``; returns the manifest's stats."""
    from tqdm import tqdm

    if config.robot not in ROBOT_NAMES:
        raise ValueError(f"unknown robot {config.robot!r}; valid choices: {list(ROBOT_NAMES)}")

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if (out / MANIFEST).is_file():
        old = DemoConfig.from_dict(read_manifest(out)["config"])
        if old.identity() != config.identity():
            raise ValueError(f"{out} holds demos made with other settings {old.identity()}; resuming "
                             f"needs the same ones {config.identity()} (or another --out)")
    _write_json(out / MANIFEST, _manifest(config, complete=False))
    todo = [k for k in range(config.num_shards) if not shard_is_complete(out / shard_name(k), config, k)]
    envs: dict[str, Any] = {}
    t0 = time.perf_counter()
    try:
        with tqdm(total=sum(len(shard_range(config, k)) for k in todo), unit="episode",
                  disable=not progress, desc="generate-data --demos") as bar:
            for k in todo:
                episodes = []
                for i in shard_range(config, k):
                    task = config.task_of(i)
                    if task not in envs:
                        envs[task] = make_env(config, task)
                    episodes.append(record_episode(envs[task], config, i))
                    bar.update(1)
                write_shard(out / shard_name(k), episodes, config, k)
    finally:
        for env in envs.values():
            env.close()
    stats = demo_stats(out, config)
    stats["last_run_seconds"] = time.perf_counter() - t0
    _write_json(out / MANIFEST, _manifest(config, complete=True, stats=stats))
    return stats


def demo_stats(out: Path, config: DemoConfig) -> dict[str, Any]:
    """Episodes, decisions, oracle success and rendering seconds over all shards."""
    n = decisions = successes = 0
    seconds = 0.0
    for k in range(config.num_shards):
        with h5py.File(out / shard_name(k), "r") as f:
            n += int(f.attrs["count"])
            decisions += int(f["action"].shape[0])
            successes += int(np.sum(f["ep_success"][()]))
            seconds += float(np.sum(f["ep_seconds"][()]))
    return {"episodes": n, "decisions": decisions, "oracle_success": successes / max(1, n),
            "episode_seconds": seconds}


def build_parser() -> argparse.ArgumentParser:
    d = DemoConfig()
    p = argparse.ArgumentParser(prog="nesy-maniskill generate-data --demos",
                                description="Render the scripted oracle's demonstrations for the end-to-end policy.")
    p.add_argument("--out", required=True, help="demo directory (created; resumed if it exists)")
    p.add_argument("--episodes", type=int, default=d.episodes)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--shard-size", type=int, default=d.shard_size, help="episodes per HDF5 shard")
    p.add_argument("--image-size", type=int, default=d.image_size)
    p.add_argument("--tasks", default=",".join(d.tasks), help="comma-separated, in turn")
    p.add_argument("--robot", default=d.robot, choices=ROBOT_NAMES)
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    try:
        config = DemoConfig(episodes=args.episodes, seed=args.seed, shard_size=args.shard_size,
                            image_size=args.image_size, robot=args.robot,
                            tasks=tuple(t.strip() for t in args.tasks.split(",") if t.strip()))
        stats = generate_demos(config, args.out, progress=not args.no_progress)
    except ValueError as e:
        raise UserError(f"generate-data --demos: {e}") from None
    print(f"{args.out}: {stats['episodes']} episodes, {stats['decisions']} decisions, oracle success "
          f"{stats['oracle_success']:.1%}, {stats['episode_seconds']:.0f} s of episodes "
          f"({stats['last_run_seconds']:.0f} s this run)")
    return 0
