"""Skills benchmark: an oracle executor runs the stacking tasks with the motion-planned skills.

The oracle plans on the truth (the plan is recomputed from the true symbolic state after
every move; see :mod:`nesy_maniskill.skills.oracle`). By default the skills also act on
the true poses, so what is measured is the skills alone; with ``--translator NAME`` they
act on the estimates of a perception run through that translator (a fresh look before
every call, the poses the skills commanded carried in as the eval runner does), and with
``--sensor LEVEL`` the env is built at one of the sensor levels of the degradation
protocol (``eval/degradation.yaml``), so the bench measures the skills on perceived
geometry while the plan stays right. Measured: per-call pick and place success, checked
against the ground truth (a pick must leave the object in the hand, a place must make
``On(x, y)`` true, or leave x on the table), whole-task success by the env's own
``evaluate``, seconds and control steps per skill call, and failures by reason. A failed
call or episode is recorded and the run goes on. When no grasp of an object can be
planned, the oracle pushes it once away from its nearest neighbour and tries again
(``push_calls``); the failed pick still counts. A call on an object perception gave no
estimate of fails as ``no_estimate`` (a pick so ends the episode; a place falls back to
the table, as after any failed place).

Reported per robot and action kind (pick, place, push): attempts, successes, their share
and the failures by reason (the JSON's ``rows``); per task and robot as before (``tasks``).

Run: ``python -m nesy_maniskill.jobs.bench.skills --seeds 10 --robots panda,ur5 --json out.json``,
or on perception: ``... --translator rgbd --sensor noisy``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from nesy_maniskill.eval.protocol_parts import FieldReader, SensorLevel
from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.skills.config import SkillConfig
from nesy_maniskill.skills.oracle import next_move, true_estimates
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import On
from nesy_maniskill.symbolic.stacks import Stacks

if TYPE_CHECKING:
    from nesy_maniskill.perception import Perceiver
    from nesy_maniskill.skills.library import SkillLibrary
    from nesy_maniskill.skills.result import SkillResult
    from nesy_maniskill.symbolic.atoms import ObjectEstimate

TASK_NAMES = ("simple_stack", "deep_stack", "clear_stack")
ROBOT_NAMES = ("panda", "ur5")
PLANNING_FAILURES = ("planning_timeout", "unreachable")
PHYSICAL_MISSES = ("grasp_missed", "grasp_slipped", "collision")
"""Pick failures worth simply trying again; planning failures get one nudge, others end the episode."""
TABLE_MIDDLE = (-0.035, 0.0)
GROUND_TRUTH_MISMATCH = {"pick": "grasp_slipped", "place": "missed_target"}
"""Reason recorded when a skill reported success that the ground truth contradicts."""
NO_ESTIMATE = "no_estimate"
"""Reason recorded when perception gave no estimate of an object the call moves the arm to."""
LEVELS_PROTOCOL = Path(__file__).resolve().parents[3] / "eval" / "degradation.yaml"
"""The protocol whose sensor levels ``--sensor`` names: the bench's levels are the eval's."""
TRUTH = "truth"
"""The label of the default estimates: the true poses, no perception."""


def protocol_levels(path: Path = LEVELS_PROTOCOL) -> dict[str, SensorLevel]:
    """The sensor levels of the protocol at ``path``, by name, read as the eval reads them."""
    data = yaml.safe_load(path.read_text())
    return {lv.name: lv for lv in FieldReader(path.parent, str(path)).sensor_levels(data["sensor_levels"])}


class Sight:
    """Where an episode's skills get their estimates: the true poses (no perceiver), or a
    fresh perception before every call with the poses the skills commanded carried in
    (:class:`~nesy_maniskill.perception.tracking.Tracker`), as the eval runner feeds them."""

    def __init__(self, env, perceiver: Perceiver | None) -> None:
        from nesy_maniskill.perception.tracking import Tracker

        self.env, self.perceiver, self.tracker = env, perceiver, Tracker()

    def reset(self, seed: int) -> None:
        """After ``env.reset(seed)``: the sensor noise restarted for ``seed``, nothing carried."""
        from nesy_maniskill.perception.tracking import Tracker

        self.tracker = Tracker()
        if self.perceiver is not None:
            self.perceiver.reseed(seed)

    def estimates(self) -> dict[str, ObjectEstimate]:
        if self.perceiver is None:
            return true_estimates(self.env)
        self.tracker, belief = self.tracker.perceived(self.perceiver.perceive().belief)
        return dict(belief.estimates)

    def moved(self, result: SkillResult) -> None:
        self.tracker = self.tracker.moved(result.moved)


@dataclass
class CallRecord:
    kind: str  # "pick" or "place"
    success: bool  # reported success confirmed by the ground truth
    failure: str | None
    steps: int
    seconds: float


@dataclass
class EpisodeRecord:
    seed: int
    success: bool
    calls: list[CallRecord] = field(default_factory=list)
    failure: str | None = None
    seconds: float = 0.0


def _stands_on_something(env, name: str) -> bool:
    return name in Stacks.of(env.unwrapped.symbolic_state()).below


def _table_rest(env, name: str) -> bool:
    """Ground truth: ``name`` stands on the table (its bottom near z = 0) and on no object."""
    u = env.unwrapped
    lo, _ = u.object_boxes()
    bottom = float(lo[u.object_names.index(name), 2])
    return bottom < 0.01 and not _stands_on_something(env, name)


def _nudge(env, lib: SkillLibrary, sight: Sight, obj: str, blockers: set[str]) -> CallRecord | None:
    """A grasp no plan reaches (a neighbour in the way of the hand, the edge of the
    reach): push the object 6 cm, away from what blocked the hand (else its nearest
    neighbour) or sideways, never farther from the robot, then let the next move try
    again. Objects standing on others stay, and so do objects perception does not see."""
    est = sight.estimates()
    if _stands_on_something(env, obj) or obj not in est or len(est) < 2:
        return None
    here = np.asarray(est[obj].position[:2])
    others = [np.asarray(e.position[:2]) for n, e in est.items() if n != obj and (n in blockers or not blockers)]
    away = here - min(others, key=lambda p: float(np.linalg.norm(p - here)))
    away /= max(1e-6, float(np.linalg.norm(away)))
    inward = np.asarray(TABLE_MIDDLE) - here
    inward /= max(1e-6, float(np.linalg.norm(inward)))
    base = np.asarray(env.unwrapped.agent.robot.pose.sp.p[:2], dtype=np.float64)
    out = None
    for d in (away + inward, inward, np.array([-away[1], away[0]]), np.array([away[1], -away[0]]), away):
        d = d / max(1e-6, float(np.linalg.norm(d)))
        if np.linalg.norm(here + 0.06 * d - base) > np.linalg.norm(here - base) + 0.01:
            continue
        result = lib.push(obj, est[obj], d, 0.06, est)
        sight.moved(result)
        out = result.outcome
        if out.steps > 0 or out.failure not in PLANNING_FAILURES:
            break
    return None if out is None else CallRecord("push", out.success, out.failure, out.steps, out.seconds)


def _call(env, lib: SkillLibrary, sight: Sight, action: SymbolicAction, rec: EpisodeRecord) -> ActionOutcome:
    """Run one pick or place on the sight's estimates and record it, checked against the truth:
    the outcome, its failure replaced where the ground truth contradicts a reported success
    (an object perception missed: a failed call of no steps, ``no_estimate``)."""
    u = env.unwrapped
    try:
        result = lib.execute(action, sight.estimates())
        sight.moved(result)
        out = result.outcome
    except ValueError:  # no estimate of an object the arm must go to (SkillLibrary.execute)
        out = ActionOutcome(action, False, failure=NO_ESTIMATE)
    obj = action.args[0]
    if action.kind is ActionKind.PICK:
        truth = u.holding() == obj
    elif action.args[1] == TABLE:
        truth = _table_rest(env, obj)
    else:
        truth = On(obj, action.args[1]) in u.symbolic_state()
    failure = out.failure
    if out.success and not truth:
        failure = GROUND_TRUTH_MISMATCH[action.kind.value]
    rec.calls.append(CallRecord(action.kind.value, out.success and truth, failure, out.steps, out.seconds))
    if failure is not None:
        rec.failure = failure
    return replace(out, success=out.success and truth, failure=failure)


def run_episode(
    env, seed: int, max_moves: int, config: SkillConfig | None = None, perceiver: Perceiver | None = None,
) -> EpisodeRecord:
    """One oracle episode: reset, then pick-and-place moves until the goal holds or a budget
    ends; the skills act on ``perceiver``'s estimates, or on the true poses without one."""
    from nesy_maniskill.skills.library import SkillLibrary  # ManiSkill: not for --help

    t0 = time.perf_counter()
    env.reset(seed=seed)
    sight = Sight(env, perceiver)
    sight.reset(seed)
    u = env.unwrapped
    lib = SkillLibrary(env, config=config, seed=seed)  # the planner's streams: repeatable runs
    rec = EpisodeRecord(seed, success=False)
    nudged: set[str] = set()
    for _ in range(max_moves):
        move = next_move(u.symbolic_state(), u.goal)
        if move is None:
            break
        obj, dest = move
        picked = _call(env, lib, sight, SymbolicAction(ActionKind.PICK, (obj,)), rec)
        if not picked.success:
            if picked.failure in PHYSICAL_MISSES:
                continue  # try again
            if picked.failure not in PLANNING_FAILURES or obj in nudged:
                break  # nothing more to try (planning failed again after the nudge, too wide, ...)
            nudged.add(obj)
            pushed = _nudge(env, lib, sight, obj, set(picked.info.get("blocked_by", ())))
            if pushed is not None:
                rec.calls.append(pushed)
            continue
        if not _call(env, lib, sight, SymbolicAction(ActionKind.PLACE, (obj, dest)), rec).success and lib.held is not None:
            _call(env, lib, sight, SymbolicAction(ActionKind.PLACE, (obj, TABLE)), rec)  # recovery: put it down anywhere
            if lib.held is not None:
                rec.failure = "stuck_holding"
                break
    else:
        if next_move(u.symbolic_state(), u.goal) is not None:
            rec.failure = rec.failure or "move_budget"
    result = lib.settle_and_evaluate()  # the env wants the goal objects static
    rec.success = bool(result["success"][0])
    if rec.success:
        rec.failure = None
    elif rec.failure is None:
        all_hold = int(result["goal_atoms_satisfied"][0]) == len(u.goal)
        rec.failure = "not_static" if all_hold and not bool(result["objects_static"][0]) else "goal_broken"
    rec.seconds = time.perf_counter() - t0
    return rec


@dataclass
class Row:
    robot: str
    task: str
    episodes: int
    task_success: float
    pick_success: float
    place_success: float
    sec_per_skill: float
    steps_per_skill: float
    pick_calls: int
    place_calls: int
    sec_per_episode: float
    push_calls: int
    failures: dict[str, int]
    episode_failures: dict[str, int]
    failed_seeds: list[int]


def summarise(robot: str, task: str, episodes: Sequence[EpisodeRecord]) -> Row:
    calls = [c for e in episodes for c in e.calls]
    picks = [c for c in calls if c.kind == "pick"]
    places = [c for c in calls if c.kind == "place"]

    def frac(xs: Sequence[bool]) -> float:
        return float(sum(xs)) / len(xs) if xs else float("nan")

    return Row(
        robot=robot,
        task=task,
        episodes=len(episodes),
        task_success=frac([e.success for e in episodes]),
        pick_success=frac([c.success for c in picks]),
        place_success=frac([c.success for c in places]),
        sec_per_skill=sum(c.seconds for c in calls) / max(1, len(calls)),
        steps_per_skill=sum(c.steps for c in calls) / max(1, len(calls)),
        pick_calls=len(picks),
        place_calls=len(places),
        push_calls=sum(c.kind == "push" for c in calls),
        sec_per_episode=sum(e.seconds for e in episodes) / max(1, len(episodes)),
        failures=dict(Counter(c.failure for c in calls if c.failure is not None)),
        episode_failures=dict(Counter(e.failure for e in episodes if not e.success)),
        failed_seeds=[e.seed for e in episodes if not e.success],
    )


ACTION_KINDS = ("pick", "place", "push")


@dataclass(frozen=True)
class ActionRow:
    """One robot's calls of one action kind over every task and seed: the issue's report
    (how often each skill works on the estimates it was given, and why it fails)."""

    robot: str
    action: str
    attempts: int
    ok: int
    share: float  # ok / attempts (nan without attempts)
    reasons: dict[str, int]  # failure -> count


def action_rows(robot: str, episodes: Sequence[EpisodeRecord]) -> list[ActionRow]:
    """Rows per action kind that ``robot`` attempted at least once, in ``ACTION_KINDS`` order."""
    calls = [c for e in episodes for c in e.calls]
    rows = []
    for kind in ACTION_KINDS:
        mine = [c for c in calls if c.kind == kind]
        if not mine:
            continue
        ok = sum(c.success for c in mine)
        rows.append(ActionRow(robot, kind, len(mine), ok, ok / len(mine),
                              dict(Counter(c.failure or "reported_failure" for c in mine if not c.success))))
    return rows


def format_table(rows: Sequence[Row]) -> str:
    head = f"{'robot':<7} {'task':<13} {'eps':>4} {'task':>6} {'pick':>6} {'place':>6} {'s/skill':>8} {'steps':>6}  failures"
    lines = [head, "-" * len(head)]
    for r in rows:
        fails = ", ".join(f"{k}={v}" for k, v in sorted(r.failures.items())) or "-"
        lines.append(
            f"{r.robot:<7} {r.task:<13} {r.episodes:>4} {r.task_success:>6.1%} {r.pick_success:>6.1%} "
            f"{r.place_success:>6.1%} {r.sec_per_skill:>8.3f} {r.steps_per_skill:>6.1f}  {fails}"
        )
    return "\n".join(lines)


def format_actions(rows: Sequence[ActionRow]) -> str:
    head = f"{'robot':<7} {'action':<7} {'attempts':>8} {'ok':>5} {'share':>7}  reasons"
    lines = [head, "-" * len(head)]
    for r in rows:
        reasons = ", ".join(f"{k}={v}" for k, v in sorted(r.reasons.items(), key=lambda kv: (-kv[1], kv[0]))) or "-"
        lines.append(f"{r.robot:<7} {r.action:<7} {r.attempts:>8} {r.ok:>5} {r.share:>7.1%}  {reasons}")
    return "\n".join(lines)


def _csv(text: str, valid: Sequence[str], what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in valid]
    if bad or not items:
        raise argparse.ArgumentTypeError(f"unknown {what} {bad or text!r}; valid choices: {list(valid)}")
    return items


def _translator(name: str) -> str:
    from nesy_maniskill.perception.registry import available_translators  # not for --help

    valid = available_translators()
    if name not in valid:
        raise argparse.ArgumentTypeError(f"unknown translator {name!r}; valid choices: {valid}")
    return name


def _level(name: str) -> SensorLevel:
    levels = protocol_levels()
    if name not in levels:
        raise argparse.ArgumentTypeError(f"unknown sensor level {name!r}; valid choices: {list(levels)}")
    return levels[name]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nesy-maniskill bench skills", description=plain(__doc__.split("\n\n")[0]))
    parser.add_argument("--seeds", type=int, default=50, help="episodes per task and robot (default 50)")
    parser.add_argument("--seed-offset", type=int, default=0, help="first episode seed")
    parser.add_argument("--robots", default="panda,ur5", type=lambda s: _csv(s, ROBOT_NAMES, "robot"))
    parser.add_argument("--tasks", default=",".join(TASK_NAMES), type=lambda s: _csv(s, TASK_NAMES, "task"))
    parser.add_argument("--object-set", default="auto", choices=("ycb", "primitive", "auto"))
    parser.add_argument("--translator", metavar="NAME", type=_translator,
                        help="act on the estimates of this perception translator (default: the true poses)")
    parser.add_argument("--sensor", metavar="LEVEL", type=_level, default="ideal",
                        help=f"sensor level of {LEVELS_PROTOCOL.parent.name}/{LEVELS_PROTOCOL.name} "
                             "the env is built at (default ideal)")
    parser.add_argument("--max-moves", type=int, default=8, help="pick-and-place moves per episode")
    parser.add_argument("--no-park", action="store_true", help="do not move the arm out of view after each skill")
    parser.add_argument("--json", metavar="PATH", help="write the rows as JSON")
    parser.add_argument("-v", "--verbose", action="store_true", help="print one line per episode")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")

    from nesy_maniskill.tasks.config import EnvConfig, make_env

    config = SkillConfig(park=not args.no_park)
    level: SensorLevel = args.sensor
    rows, actions = [], []
    for robot in args.robots:
        robot_episodes = []
        for task in args.tasks:
            env = make_env(
                level.world(EnvConfig(task=task, robot=robot, object_set=args.object_set)),
                obs_mode="none", control_mode="pd_joint_pos", sim_backend="cpu",
                render_mode=None if args.translator is None else "rgb_array",
            )
            perceiver = None
            if args.translator is not None:
                from nesy_maniskill.perception import Perceiver, make_translator

                perceiver = Perceiver(env, make_translator(args.translator))
            episodes = []
            for seed in range(args.seed_offset, args.seed_offset + args.seeds):
                ep = run_episode(env, seed, args.max_moves, config, perceiver)
                episodes.append(ep)
                if args.verbose:
                    calls = " ".join(f"{c.kind}{'' if c.success else '!' + str(c.failure)}" for c in ep.calls)
                    print(f"{robot} {task} seed {seed}: {'ok' if ep.success else 'FAIL ' + str(ep.failure)} "
                          f"{ep.seconds:.1f}s  {calls}", file=sys.stderr, flush=True)
            env.close()
            rows.append(summarise(robot, task, episodes))
            robot_episodes += episodes
        actions += action_rows(robot, robot_episodes)
    settings = {
        "translator": args.translator or TRUTH,
        "sensor": level.name,
        "level": level.to_dict(),
        "tasks": args.tasks,
        "seeds": args.seeds,
        "seed_offset": args.seed_offset,
        "object_set": args.object_set,
        "max_moves": args.max_moves,
        "config": asdict(config),
    }
    print(f"estimates: {args.translator or 'true poses'}, sensor level {level.name} {level.to_dict()}")
    print(format_actions(actions))
    print()
    print(format_table(rows))
    if args.json:
        payload = {"rows": [asdict(r) for r in actions], "settings": settings, "tasks": [asdict(r) for r in rows]}
        with open(args.json, "w") as f:
            json.dump(payload, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
