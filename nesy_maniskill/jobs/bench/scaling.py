"""``nesy-maniskill bench scaling``: episodes per hour, process pool vs Ray actors.

Runs one protocol (default ``eval/smoke.yaml``, 8 episodes) from scratch once per
backend setting, into a fresh run folder each, and prints a Markdown table of wall time
(everything: Ray start, actor start, env builds, shader compilation, episodes) and
episodes per hour, plus the machine's load, since a shared machine's numbers say as
much about its other users. "Once started" is the rate with every worker busy with
median-length episodes (workers x 3600 / the median episode's own wall time): what a
long protocol approaches, where start-up is amortised. It also checks that every setting gave each episode the
same success and action count (same protocol, same seeds). ``docs/scaling.md`` keeps
the table of the last measurement.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from nesy_maniskill.eval.backends import DEFAULT_BACKEND
from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.store import DB_NAME, ResultStore
from nesy_maniskill.jobs.ray.cluster import RayOptions
from nesy_maniskill.jobs.ray.eval_ray import RayBackend

DEFAULT_PROTOCOL = Path(__file__).resolve().parents[3] / "eval" / "smoke.yaml"
SETTINGS: dict[str, tuple[int, RayOptions | None]] = {
    "pool, 2 workers": (2, None),
    "ray, 1 actor": (1, RayOptions(actors=1)),
    "ray, 2 actors": (2, RayOptions(actors=2)),
}
"""Label -> (workers, Ray options or None for the process pool)."""


@dataclass(frozen=True)
class Measurement:
    label: str
    episodes: int
    errors: int
    wall_s: float
    load_before: float
    load_after: float
    outcomes: dict
    parallel: int  # workers or actors
    episode_s: float  # median wall time of one episode, as the episode measured it

    @property
    def per_hour(self) -> float:
        return self.episodes / self.wall_s * 3600.0

    @property
    def steady_per_hour(self) -> float:
        """The rate once started: every worker busy with median-length episodes."""
        return self.parallel * 3600.0 / self.episode_s


def measure(protocol: Protocol, label: str, workers: int, ray: RayOptions | None, root: Path) -> Measurement:
    out = root / label.replace(", ", "-").replace(" ", "_")
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    backend = DEFAULT_BACKEND if ray is None else RayBackend(ray)
    result = evaluate(protocol, out, workers=workers, progress=False, report=False, backend=backend)
    wall = time.perf_counter() - t0
    with ResultStore(out / DB_NAME) as store:
        rows = store.rows()
    outcomes = {r.key: (r.success, r.actions) for r in rows}
    parallel = ray.actors if ray is not None and ray.actors else max(workers, 1)
    return Measurement(label, result.ran, result.errors, wall, load, os.getloadavg()[0], outcomes,
                       min(parallel, len(rows)), statistics.median(r.wall_s for r in rows))


def table(rows: Sequence[Measurement]) -> str:
    """One line per setting: every round's wall time, the median rate, the load seen."""
    lines = ["| backend | episodes | crashed | wall time per round (s) | episodes / hour, whole run "
             "(median) | median episode (s) | episodes / hour once started | load (1 min) |",
             "|---|---|---|---|---|---|---|---|"]
    for label in dict.fromkeys(m.label for m in rows):
        ms = [m for m in rows if m.label == label]
        loads = [x for m in ms for x in (m.load_before, m.load_after)]
        lines.append(
            f"| {label} | {ms[0].episodes} | {sum(m.errors for m in ms)} | "
            f"{', '.join(f'{m.wall_s:.0f}' for m in ms)} | {statistics.median(m.per_hour for m in ms):.0f} | "
            f"{statistics.median(m.episode_s for m in ms):.1f} | "
            f"{statistics.median(m.steady_per_hour for m in ms):.0f} | {min(loads):.1f}-{max(loads):.1f} |"
        )
    return "\n".join(lines)


def as_json(rows: Sequence[Measurement]) -> dict:
    """The table's figures, one entry per setting, each round's run kept."""
    out: dict[str, dict] = {}
    for label in dict.fromkeys(m.label for m in rows):
        ms = [m for m in rows if m.label == label]
        out[label] = {
            "episodes": ms[0].episodes, "crashed": sum(m.errors for m in ms), "parallel": ms[0].parallel,
            "wall_s": [m.wall_s for m in ms],
            "episodes_per_hour": statistics.median(m.per_hour for m in ms),
            "median_episode_s": statistics.median(m.episode_s for m in ms),
            "episodes_per_hour_once_started": statistics.median(m.steady_per_hour for m in ms),
            "load": [min(m.load_before for m in ms), max(m.load_after for m in ms)],
        }
    return {"settings": out}


def main(argv: Sequence[str] | None = None) -> int:
    from nesy_maniskill.jobs.cli import plain

    p = argparse.ArgumentParser(prog="nesy-maniskill bench scaling", description=plain(__doc__.splitlines()[0]))
    p.add_argument("--protocol", type=Path, default=DEFAULT_PROTOCOL, help="protocol YAML (default: smoke)")
    p.add_argument("--only", choices=list(SETTINGS), action="append",
                   help="measure only these settings (repeatable; default: all)")
    p.add_argument("--rounds", type=int, default=1,
                   help="measure every setting this many times, interleaved (the load drifts)")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here (default: a temp dir)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="also write the figures as JSON")
    args = p.parse_args(argv)
    protocol = Protocol.load(args.protocol)
    print(f"{protocol.name}: {len(protocol.jobs())} episodes; {os.cpu_count()} CPUs "
          f"({platform.processor() or platform.machine()}), load {os.getloadavg()[0]:.1f}", flush=True)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        for r in range(args.rounds):
            for label in args.only or list(SETTINGS):
                workers, ray = SETTINGS[label]
                results.append(m := measure(protocol, label, workers, ray, root / f"round{r}"))
                print(f"  round {r + 1}, {label}: {m.episodes} episodes in {m.wall_s:.0f} s", flush=True)
    print(table(results))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(as_json(results), indent=2) + "\n")
    differ = sorted({k for m in results for k in m.outcomes if m.outcomes[k] != results[0].outcomes.get(k)})
    if not differ:
        print("same (success, actions) per episode in every run")
    for key in differ:
        seen = ", ".join(f"{m.label}: {m.outcomes.get(key)}" for m in results)
        print(f"(success, actions) of {'/'.join(map(str, key))} differ: {seen}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
