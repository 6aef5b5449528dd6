"""The results store: one SQLite row per finished episode, written the moment it ends.

A run folder (``runs/<protocol>/``) holds ``results.sqlite`` and ``protocol.yaml``.
Rows are committed one by one, so killing a run loses only the episodes in flight, and
re-running the same command skips every row already there. SQLite rather than CSV/JSON
lines because a half-written row cannot exist and the report can read the store while a
run is still writing it (WAL mode).

A row counts for a protocol when it is the row of one of the protocol's jobs: the same
(task, robot, policy label, seed) *and* the same episode spec hash
(:mod:`nesy_maniskill.eval.identity`), since the spec is all a result depends on. So a
run folder survives a changed protocol (:func:`open_run`): the episodes whose specs are
unchanged still count, only the others run, and rows of other specs stay in the store,
uncounted. Each row also keeps the config hash of the protocol that ran it (unique per
key with it, so one protocol cannot hold two rows of one job).

The store also keeps the current protocol (resolved) and its hash in a ``meta`` table, so
a report can be rebuilt from ``results.sqlite`` alone.

Each episode's :class:`~nesy_maniskill.eval.episode.Verdict` has its own columns. Stores
written before it did carried the verdict appended to the failure string; opening such
a store migrates it once (:func:`migrate_verdicts`), so old run folders still resume
and still report. Stores from before the spec hash get its column, filled from each row's
``spec`` (:func:`refresh_spec_hashes`).
"""

from __future__ import annotations

import json
import platform
import re
import sqlite3
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from nesy_maniskill.errors import UserError
from nesy_maniskill.eval.episode import EpisodeResult, Verdict
from nesy_maniskill.eval.identity import (
    SCHEME,
    JobKey,
    job_hashes,
    spec_hash,
    spec_to_json,
    stored_spec_hash,
)
from nesy_maniskill.eval.protocol import EXECUTION_KEYS, Job, Protocol, config_hash_of
from nesy_maniskill.eval.protocol_parts import ProtocolError
from nesy_maniskill.eval.provenance import COMMIT_KEY, git_commit
from nesy_maniskill.eval.records import to_jsonable

DB_NAME = "results.sqlite"
PROTOCOL_NAME = "protocol.yaml"
VERSIONED = {
    "nesy_maniskill": "nesy-maniskill", "mani_skill": "mani-skill", "sapien": "sapien", "torch": "torch",
    "numpy": "numpy",
}
"""Versions stored with every row: module name -> distribution name."""


def versions() -> dict[str, str]:
    """Versions of the code that produces results (package metadata, no imports) and the
    git commit of this checkout (see :mod:`nesy_maniskill.eval.provenance`)."""
    out = {}
    for key, dist in VERSIONED.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    out["python"] = platform.python_version()
    out[COMMIT_KEY] = git_commit()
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
    object_set: str = ""  # the set built ("ycb" or "primitive"); "" in stores from before it was kept
    verdict: Verdict | None = None  # None for crashed episodes and old rows without one
    spec_hash: str = ""  # the spec's (identity.spec_hash); "" only in rows built by hand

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
            finished_at=_now(), object_set=job.spec.env.object_set, verdict=result.verdict,
            spec_hash=spec_hash(job.spec),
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
            spec=spec_to_json(job.spec), finished_at=_now(), object_set=job.spec.env.object_set,
            spec_hash=spec_hash(job.spec),
        )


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
_ADDED_COLUMNS = {"object_set": "TEXT NOT NULL DEFAULT ''", "spec_hash": "TEXT"}
"""Columns added since the first schema: :func:`_migrate` adds them to every store that
lacks them (old run folders open, their rows read with the default). ``spec_hash`` may
be NULL for the moment between a row's insert by older code and the next open."""


def _migrate(db: sqlite3.Connection) -> None:
    """Bring a store of any earlier schema up to this one: the plain added columns, then
    the verdict columns (:func:`migrate_verdicts`, which also fills them from old rows),
    then the spec hashes (:func:`refresh_spec_hashes`)."""
    have = {row[1] for row in db.execute("PRAGMA table_info(episodes)")}
    for name, declaration in _ADDED_COLUMNS.items():
        if name not in have:
            db.execute(f"ALTER TABLE episodes ADD COLUMN {name} {declaration}")
    db.commit()
    migrate_verdicts(db)
    refresh_spec_hashes(db)


def refresh_spec_hashes(db: sqlite3.Connection) -> int:
    """Fill ``spec_hash`` from ``spec`` where it is missing; returns how many rows changed.

    The column caches a function of the ``spec`` column, and that function changes when
    :class:`~nesy_maniskill.eval.episode.EpisodeSpec` gains a field (old specs take its
    default, see :mod:`~nesy_maniskill.eval.identity`). So the store keeps the scheme its
    hashes were taken under (``meta``): under another one (or none: a store from before
    the column) every row is hashed again; otherwise only rows that older code inserted
    without a hash are (hashing all on every open would cost seconds on a big store)."""
    held = db.execute("SELECT value FROM meta WHERE key = ?", (_SCHEME_KEY,)).fetchone()
    same = held is not None and json.loads(held[0]) == SCHEME
    query = "SELECT id, spec, spec_hash FROM episodes" + (" WHERE spec_hash IS NULL" if same else "")
    stale = [
        (digest, rid) for rid, spec, stored in db.execute(query)
        if (digest := stored_spec_hash(json.loads(spec))) != stored
    ]
    if stale or not same:
        with db:
            db.executemany("UPDATE episodes SET spec_hash = ? WHERE id = ?", stale)
            db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (_SCHEME_KEY, json.dumps(SCHEME)))
    return len(stale)


_SCHEME_KEY = "spec_hash_scheme"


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


class StoreError(UserError, ValueError):
    """A results store SQLite cannot read (not a database, or damaged)."""


class ResultStore:
    """``results.sqlite`` of one run folder (use as a context manager, or call :meth:`close`)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path)
        try:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.executescript(_SCHEMA)
            _migrate(self._db)
        except sqlite3.DatabaseError as e:
            self._db.close()
            raise StoreError(f"{self.path} is not a readable results store (corrupted?): {e}") from None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()

    # ------------------------------------------------------------------ rows
    def add(self, row: EpisodeRow) -> None:
        """Insert and commit one row (a row of the same key and config hash is replaced).
        Its spec hash is taken from its spec, the one source of it."""
        values = [
            json.dumps(getattr(row, c)) if c in _JSON_COLUMNS
            else stored_spec_hash(row.spec) if c == "spec_hash" else getattr(row, c)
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

    def _counted(self, jobs: Mapping[JobKey, str]) -> list[int]:
        """Ids of the rows that count for ``jobs`` (key -> spec hash): one per job, the
        latest where a job has several (a key and spec run again under another config
        hash by older code, whose store counted only its newest protocol's rows)."""
        latest: dict[JobKey, int] = {}
        query = "SELECT id, task, robot, policy, seed, spec_hash FROM episodes ORDER BY id"
        for rid, *key, digest in self._db.execute(query):
            if jobs.get(key := tuple(key)) == digest:
                latest[key] = rid
        return sorted(latest.values())

    def count(self, jobs: Mapping[JobKey, str] | None = None) -> int:
        """How many rows the store holds (that count for ``jobs``, if given)."""
        if jobs is not None:
            return len(self._counted(jobs))
        return self._db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]

    def rows(self, jobs: Mapping[JobKey, str] | None = None) -> list[EpisodeRow]:
        """All rows (those that count for ``jobs``, key -> spec hash, if given), in the
        order they were written."""
        query = f"SELECT {', '.join(_ALL_COLUMNS)} FROM episodes"
        if jobs is not None:
            query += f" WHERE id IN ({', '.join(map(str, self._counted(jobs)))})"
        out = []
        for values in self._db.execute(query + " ORDER BY id"):
            data = dict(zip(_ALL_COLUMNS, values, strict=True))
            for c in _JSON_COLUMNS:
                data[c] = json.loads(data[c])
            data["success"] = bool(data["success"])
            data["verdict"] = _verdict({c: data.pop(c) for c in _VERDICT_COLUMNS})
            data["spec_hash"] = data["spec_hash"] or stored_spec_hash(data["spec"])  # NULL: see _ADDED_COLUMNS
            out.append(EpisodeRow(**data))
        return out

    def delete_errors(self, jobs: Mapping[JobKey, str]) -> int:
        """Drop the crashed episodes that count for ``jobs`` so that they run again;
        returns how many. Crashed rows of other specs are left alone."""
        with self._db:
            cur = self._db.execute(
                f"DELETE FROM episodes WHERE error IS NOT NULL AND id IN ({', '.join(map(str, self._counted(jobs)))})"
            )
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

    The first run saves the protocol there. A later run may bring a changed protocol:
    its jobs whose episode specs did not change keep their stored rows (see the module
    doc), so the new protocol is saved in place of the old one, which is kept as
    ``protocol.<its config hash>.yaml``, and one line on stderr names the fields that
    differ and how many stored episodes still count.
    """
    out = Path(out)
    saved_path = out / PROTOCOL_NAME
    if saved_path.exists() and not saved_path.is_file():
        raise UserError(f"run folder {out}: {saved_path} is not a file; move it away or use a new --out")
    saved = _read_saved(saved_path) if saved_path.exists() else None
    out.mkdir(parents=True, exist_ok=True)
    store = ResultStore(out / DB_NAME)
    if saved is None:
        protocol.save(saved_path)
    elif (old_hash := config_hash_of(saved)) != protocol.config_hash:
        kept = out / f"protocol.{old_hash}.yaml"
        saved_path.replace(kept)
        protocol.save(saved_path)
        jobs = job_hashes(protocol.jobs())
        counted = store.count(jobs)
        print(f"{out}: the protocol changed ({'; '.join(_changes(saved, protocol.to_dict()))}); "
              f"{counted} of {store.count()} stored episodes still count, {len(jobs) - counted} of its "
              f"{len(jobs)} episodes are to run; the previous protocol is kept as {kept.name}", file=sys.stderr)
    store.set_meta("protocol", protocol.to_dict())
    store.set_meta("config_hash", protocol.config_hash)
    return store


def _read_saved(path: Path) -> dict[str, Any]:
    """A run folder's saved protocol as data, unvalidated: it is only compared and kept,
    so one this code would no longer accept (a policy since renamed) does not block the folder."""
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ProtocolError(f"{path} is not valid YAML ({e}); move it away or use a new --out") from None
    if not isinstance(data, Mapping):
        raise ProtocolError(f"{path} is not a protocol (a {type(data).__name__}); move it away or use a new --out")
    return dict(data)


def _changes(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """The result-determining fields in which two protocols (dict form) differ, short
    enough for one line: policies by label, other values where they are short."""
    out = []
    for key in dict.fromkeys([*old, *new]):
        a, b = old.get(key), new.get(key)
        if key in EXECUTION_KEYS or a == b:
            continue
        if key == "policies" and isinstance(a, list) and all(isinstance(p, Mapping) for p in a):
            before = {p.get("label", p.get("name")): p for p in a or []}
            after = {p["label"]: p for p in b or []}
            parts = [f"{what} {', '.join(labels)}" for what, labels in (
                ("added", [k for k in after if k not in before]),
                ("removed", [k for k in before if k not in after]),
                ("changed", [k for k in after if k in before and before[k] != after[k]]),
            ) if labels]
            out.append(f"policies: {'; '.join(parts) or 'order'}")
        elif len(f"{a!r}{b!r}") <= 60:
            out.append(f"{key}: {a!r} -> {b!r}")
        else:
            out.append(key)
    return out


@dataclass(frozen=True)
class StoredRun:
    """What a report reads from a run folder: its protocol, parsed, and the rows that count for it."""

    protocol: Protocol | None  # None: a store without one, or with one this code cannot read
    rows: list[EpisodeRow]  # the rows that count for the protocol, in the order written
    others: int  # stored rows that count for no job of the protocol (other settings)


def load_run(run_dir: str | Path) -> StoredRun:
    """A run folder's protocol, as its store keeps it (:meth:`Protocol.from_stored`), with
    the rows of its jobs' keys and spec hashes. A stored protocol whose form this code no
    longer reads gets the rows of its config hash, as stores were read before spec hashes,
    and no protocol; a store without protocol meta, all rows."""
    path = Path(run_dir) / DB_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no results store in {run_dir} (expected {path})")
    with ResultStore(path) as store:
        stored = store.meta("protocol")
        if stored is None:
            return StoredRun(None, store.rows(), 0)
        try:
            protocol = Protocol.from_stored(stored, source=f"{path} (stored protocol)")
        except ProtocolError:
            config_hash = store.meta("config_hash")
            rows = [r for r in store.rows() if r.config_hash == config_hash]
            return StoredRun(None, rows, store.count() - len(rows))
        rows = store.rows(job_hashes(protocol.jobs()))
        return StoredRun(protocol, rows, store.count() - len(rows))
