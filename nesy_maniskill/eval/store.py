"""The results store: one SQLite row per finished episode, written the moment it ends.

A run folder (``runs/<protocol>/``) holds ``results.sqlite`` and ``protocol.yaml``.
Rows are keyed by (task, robot, policy label, seed, config hash) and committed one by
one, so killing a run loses only the episodes in flight, and re-running the same
command skips every row already there. SQLite rather than CSV/JSON lines because the
key is enforced by the database, a half-written row cannot exist, and the report can
read the store while a run is still writing it (WAL mode).

The store also keeps the protocol (resolved) and its hash in a ``meta`` table, so a
report can be rebuilt from ``results.sqlite`` alone.

Each episode's :class:`~nesy_maniskill.eval.episode.Verdict` has its own columns. Stores
written before it did carried the verdict appended to the failure string; opening such
a store migrates it once (:func:`migrate_verdicts`), so old run folders still resume
and still report.
"""

from __future__ import annotations

import json
import platform
import re
import sqlite3
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from nesy_maniskill.eval.episode import EpisodeResult, EpisodeSpec, Verdict
from nesy_maniskill.eval.protocol import Job, Protocol, ProtocolError
from nesy_maniskill.eval.records import to_jsonable
from nesy_maniskill.eval.settings import thaw_settings

DB_NAME = "results.sqlite"
PROTOCOL_NAME = "protocol.yaml"
VERSIONED = {"nesy_maniskill": "nesy-maniskill", "mani_skill": "mani-skill", "sapien": "sapien", "torch": "torch"}
"""Versions stored with every row: module name -> distribution name."""


def versions() -> dict[str, str]:
    """Versions of the code that produces results (read from package metadata, no imports)."""
    out = {}
    for key, dist in VERSIONED.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    out["python"] = platform.python_version()
    return out


@dataclass(frozen=True)
class EpisodeRow:
    """One stored episode. ``error`` holds a traceback when the episode crashed."""

    task: str
    robot: str
    policy: str  # the protocol's label
    policy_name: str  # the registered policy
    trial: int
    seed: int
    success: bool
    actions: int
    info_actions: int
    plan_ms: list[float]
    perception_ms: list[float]
    wall_s: float
    failure: str | None
    error: str | None
    versions: dict[str, str]
    config_hash: str
    decisions: list[dict[str, Any]]
    spec: dict[str, Any]
    finished_at: str = ""
    verdict: Verdict | None = None  # None for crashed episodes and old rows without one

    @property
    def key(self) -> tuple[str, str, str, int]:
        return (self.task, self.robot, self.policy, self.seed)

    @classmethod
    def from_result(
        cls, job: Job, result: EpisodeResult, config_hash: str, versions: Mapping[str, str]
    ) -> EpisodeRow:
        return cls(
            task=job.spec.task, robot=job.spec.robot, policy=job.label, policy_name=job.spec.policy,
            trial=job.trial, seed=job.spec.seed, success=bool(result.success),
            actions=int(result.actions), info_actions=int(result.info_actions),
            plan_ms=[float(v) for v in result.plan_ms],
            perception_ms=[float(v) for v in result.perception_ms],
            wall_s=float(result.wall_s), failure=result.failure, error=None,
            versions=dict(versions), config_hash=config_hash,
            decisions=to_jsonable(list(result.decisions)), spec=spec_to_json(job.spec),
            finished_at=_now(), verdict=result.verdict,
        )

    @classmethod
    def from_error(
        cls, job: Job, message: str, traceback: str, wall_s: float, config_hash: str,
        versions: Mapping[str, str],
    ) -> EpisodeRow:
        return cls(
            task=job.spec.task, robot=job.spec.robot, policy=job.label, policy_name=job.spec.policy,
            trial=job.trial, seed=job.spec.seed, success=False, actions=0, info_actions=0,
            plan_ms=[], perception_ms=[], wall_s=float(wall_s), failure=f"error: {message}",
            error=traceback, versions=dict(versions), config_hash=config_hash, decisions=[],
            spec=spec_to_json(job.spec), finished_at=_now(),
        )


def spec_to_json(spec: EpisodeSpec) -> dict[str, Any]:
    out = to_jsonable({f.name: getattr(spec, f.name) for f in fields(spec)})
    out["policy_config"] = to_jsonable(thaw_settings(spec.policy_config))
    out["translator_config"] = to_jsonable(thaw_settings(spec.translator_config))
    return out


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


_JSON_COLUMNS = ("plan_ms", "perception_ms", "versions", "decisions", "spec")
_COLUMNS = tuple(f.name for f in fields(EpisodeRow) if f.name != "verdict")
_VERDICT_COLUMNS = tuple(f.name for f in fields(Verdict))
"""One nullable INTEGER column per :class:`Verdict` field (counts and flags; all NULL: no verdict)."""
_ALL_COLUMNS = (*_COLUMNS, *_VERDICT_COLUMNS)
_SCHEMA = """
CREATE TABLE IF NOT EXISTS episodes (
    id INTEGER PRIMARY KEY,
    task TEXT NOT NULL, robot TEXT NOT NULL, policy TEXT NOT NULL, policy_name TEXT NOT NULL,
    trial INTEGER NOT NULL, seed INTEGER NOT NULL, success INTEGER NOT NULL,
    actions INTEGER NOT NULL, info_actions INTEGER NOT NULL,
    plan_ms TEXT NOT NULL, perception_ms TEXT NOT NULL, wall_s REAL NOT NULL,
    failure TEXT, error TEXT, versions TEXT NOT NULL, config_hash TEXT NOT NULL,
    decisions TEXT NOT NULL, spec TEXT NOT NULL, finished_at TEXT NOT NULL,
    UNIQUE (task, robot, policy, seed, config_hash)
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""

_OLD_VERDICT = re.compile(r" \[goal atoms (\d+)/(\d+), static (True|False), holding (True|False)\]$")
"""How stores before the verdict columns appended the verdict to a failed episode's reason."""


def migrate_verdicts(db: sqlite3.Connection) -> int:
    """Give a store the verdict columns, if it lacks them, and fill them for its old rows.

    Old rows kept the verdict only for failed episodes, appended to ``failure``: it is
    parsed once here into the columns and cut from the reason. Whether the goal held at
    some decision was not measured then, so ``success_once`` stays NULL; successful and
    crashed old rows get no verdict. Returns how many rows got one."""
    def columns() -> set[str]:
        return {r[1] for r in db.execute("PRAGMA table_info(episodes)")}

    if set(_VERDICT_COLUMNS) <= columns():
        return 0
    migrated = 0
    # One transaction, DDL included, holding the write lock from the start: a store is
    # migrated completely or not at all, and by one process (a report opening the store
    # of a run that is starting finds it migrated once the lock is free).
    db.execute("BEGIN IMMEDIATE")
    with db:  # commits, or rolls back on an exception
        present = columns()
        if set(_VERDICT_COLUMNS) <= present:  # another process migrated it meanwhile
            return 0
        for name in _VERDICT_COLUMNS:
            if name not in present:
                db.execute(f"ALTER TABLE episodes ADD COLUMN {name} INTEGER")
        rows = db.execute("SELECT id, failure FROM episodes WHERE failure IS NOT NULL").fetchall()
        for rid, failure in rows:
            m = _OLD_VERDICT.search(failure)
            if m is None:
                continue
            satisfied, total, static, holding = m.groups()
            db.execute(
                "UPDATE episodes SET failure = ?, goal_atoms = ?, goal_total = ?, static = ?, "
                "hand_empty = ?, success_at_end = 0 WHERE id = ?",
                (failure[: m.start()], int(satisfied), int(total), static == "True", holding == "False", rid),
            )
            migrated += 1
    return migrated


class ResultStore:
    """``results.sqlite`` of one run folder (use as a context manager, or call :meth:`close`)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.executescript(_SCHEMA)
        migrate_verdicts(self._db)

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()

    # ------------------------------------------------------------------ rows
    def add(self, row: EpisodeRow) -> None:
        """Insert and commit one row (a row with the same key is replaced)."""
        values = [
            json.dumps(getattr(row, c)) if c in _JSON_COLUMNS else getattr(row, c)
            for c in _COLUMNS
        ]
        verdict = asdict(row.verdict) if row.verdict is not None else {}
        values += [verdict.get(c) for c in _VERDICT_COLUMNS]
        self._db.execute(
            f"INSERT OR REPLACE INTO episodes ({', '.join(_ALL_COLUMNS)}) "
            f"VALUES ({', '.join('?' * len(_ALL_COLUMNS))})",
            values,
        )
        self._db.commit()

    def rows(self, config_hash: str | None = None) -> list[EpisodeRow]:
        """All rows (of one config hash if given), in the order they were written."""
        query = f"SELECT {', '.join(_ALL_COLUMNS)} FROM episodes"
        args: tuple = ()
        if config_hash is not None:
            query, args = query + " WHERE config_hash = ?", (config_hash,)
        out = []
        for values in self._db.execute(query + " ORDER BY id", args):
            data = dict(zip(_ALL_COLUMNS, values, strict=True))
            for c in _JSON_COLUMNS:
                data[c] = json.loads(data[c])
            data["success"] = bool(data["success"])
            data["verdict"] = _verdict({c: data.pop(c) for c in _VERDICT_COLUMNS})
            out.append(EpisodeRow(**data))
        return out

    def finished(self, config_hash: str) -> set[tuple[str, str, str, int]]:
        """Keys (task, robot, policy label, seed) of the episodes already stored."""
        cur = self._db.execute(
            "SELECT task, robot, policy, seed FROM episodes WHERE config_hash = ?", (config_hash,)
        )
        return {tuple(r) for r in cur}

    def delete_errors(self, config_hash: str) -> int:
        """Drop the crashed episodes of a protocol so that they run again; returns how many."""
        cur = self._db.execute(
            "DELETE FROM episodes WHERE config_hash = ? AND error IS NOT NULL", (config_hash,)
        )
        self._db.commit()
        return cur.rowcount

    # ------------------------------------------------------------------ meta
    def set_meta(self, key: str, value: Any) -> None:
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))
        self._db.commit()

    def meta(self, key: str) -> Any:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])


def _verdict(columns: Mapping[str, Any]) -> Verdict | None:
    if columns["goal_atoms"] is None:
        return None
    once = columns["success_once"]
    return Verdict(
        goal_atoms=int(columns["goal_atoms"]), goal_total=int(columns["goal_total"]),
        static=bool(columns["static"]), hand_empty=bool(columns["hand_empty"]),
        success_once=None if once is None else bool(once), success_at_end=bool(columns["success_at_end"]),
    )


def open_run(out: str | Path, protocol: Protocol) -> ResultStore:
    """Open (or start) the run folder ``out`` for ``protocol``.

    The first run saves the protocol there; later runs must bring the same protocol
    (same config hash), otherwise they are refused, since their rows would not be
    comparable with the stored ones.
    """
    out = Path(out)
    saved_path = out / PROTOCOL_NAME
    if saved_path.is_file():
        saved = Protocol.load(saved_path)
        if saved.config_hash != protocol.config_hash:
            diffs = "; ".join(saved.differences(protocol))
            raise ProtocolError(
                f"run folder {out} holds results of a different protocol ({PROTOCOL_NAME}, config "
                f"hash {saved.config_hash}; this one is {protocol.config_hash}). Fields that differ: "
                f"{diffs}. Use a new --out folder for the changed protocol."
            )
    else:
        out.mkdir(parents=True, exist_ok=True)
        protocol.save(saved_path)
    store = ResultStore(out / DB_NAME)
    store.set_meta("protocol", protocol.to_dict())
    store.set_meta("config_hash", protocol.config_hash)
    return store


def load_rows(run_dir: str | Path) -> tuple[list[EpisodeRow], dict[str, Any] | None]:
    """The rows of a run folder's protocol and that protocol (as stored), or all rows
    and ``None`` for a store without protocol meta."""
    path = Path(run_dir) / DB_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no results store in {run_dir} (expected {path})")
    with ResultStore(path) as store:
        config_hash = store.meta("config_hash")
        return store.rows(config_hash), store.meta("protocol")
