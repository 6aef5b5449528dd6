"""Evaluation on Ray actors (a local Ray started by the backend, ``ray.init(num_cpus=N)``,
no dashboard): the same rows as the process pool, retries when an actor is killed,
recycled actors, resume across backends and Ctrl-C."""

import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import episode_fns
import pytest
from episode_fns import make_protocol

from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.pool import RunContext
from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.store import DB_NAME, ResultStore
from nesy_maniskill.jobs.ray.cluster import RayOptions
from nesy_maniskill.jobs.ray.eval_ray import RayBackend, run_jobs_ray

ray = pytest.importorskip("ray")
ROOT = Path(__file__).resolve().parents[3]


def _rows(out):
    with ResultStore(out / DB_NAME) as store:
        return store.rows()


def _outcome(row):
    return (row.success, row.actions, row.info_actions, row.verdict, row.failure,
            [d["action"] for d in row.decisions])


@pytest.mark.slow
def test_smoke_episodes_on_ray_match_the_process_pool(tmp_path):
    """Two smoke episodes through the real runner and simulator, each on a fresh worker
    process (pool) or actor (Ray): the same outcome per episode."""
    smoke = Protocol.load(ROOT / "eval" / "smoke.yaml")
    keep = {"nesy", "symbolic-threshold"}
    protocol = replace(smoke, trials=1, policies=tuple(p for p in smoke.policies if p.label in keep))
    assert len(protocol.jobs()) == 2
    pool = evaluate(protocol, tmp_path / "pool", workers=2, progress=False, report=False)
    on_ray = evaluate(protocol, tmp_path / "ray", progress=False, report=False,
                      backend=RayBackend(RayOptions(actors=2)))
    assert pool.ran == on_ray.ran == 2 and pool.errors == on_ray.errors == 0
    by_pool = {r.key: r for r in _rows(tmp_path / "pool")}
    by_ray = {r.key: r for r in _rows(tmp_path / "ray")}
    assert set(by_pool) == set(by_ray) == {j.key for j in protocol.jobs()}
    for key, row in by_pool.items():
        assert row.verdict is not None and row.actions >= 1
        assert _outcome(by_ray[key]) == _outcome(row), key
    assert {p.name for p in (tmp_path / "ray" / "frames").glob("*.npz")} == {
        p.name for p in (tmp_path / "pool" / "frames").glob("*.npz")} != set()


def _run(jobs, fn="episode_fns:scripted_marking", **kw):
    ctx = RunContext("h", {"x": "1"})
    rows, dispatched = [], []
    hook = kw.pop("hook", None)

    def on_dispatch(job, attempt, actor):
        dispatched.append((job.key, attempt))
        if hook is not None:
            hook(job, attempt, actor)

    run_jobs_ray(jobs, rows.append, ctx, RayOptions(**kw), episode_fn=fn, on_dispatch=on_dispatch)
    return rows, dispatched


def _marks(folder, job, count):
    """The pids of the processes that started ``job`` (waiting until ``count`` did)."""
    stem = f"{job.spec.task}-{job.spec.robot}-{job.spec.policy}-{job.spec.seed}-"
    deadline = time.monotonic() + 120
    while len(found := sorted(folder.glob(stem + "*"), key=lambda p: p.stat().st_mtime_ns)) < count:
        assert time.monotonic() < deadline, f"{stem} never started"
        time.sleep(0.02)
    return [int(p.name.removeprefix(stem)) for p in found]


@pytest.mark.slow
def test_an_actor_killed_mid_episode_costs_one_retry_then_an_error_row(tmp_path, monkeypatch):
    monkeypatch.setenv(episode_fns.MARKS, str(tmp_path))  # the local Ray's actors inherit it
    jobs = make_protocol(robots=["panda"], tasks=["simple_stack"]).jobs()  # 6 jobs, one cell
    retried, doomed = jobs[1], jobs[3]

    def kill_mid_episode(job, attempt, actor):
        if (job.key == retried.key and attempt == 1) or job.key == doomed.key:  # doomed dies on both attempts
            _marks(tmp_path, job, attempt)  # it is inside the episode now
            ray.kill(actor)

    rows, dispatched = _run(jobs, actors=2, hook=kill_mid_episode)
    assert not ray.is_initialized()  # the backend started Ray, and shut it down
    assert sorted(r.key for r in rows) == sorted(j.key for j in jobs)  # the run finished
    assert Counter(k for k, _ in dispatched) == Counter(
        {j.key: 1 for j in jobs} | {retried.key: 2, doomed.key: 2})
    by_key = {r.key: r for r in rows}
    killed, rerun = _marks(tmp_path, retried, 2)
    row = by_key[retried.key]
    assert row.error is None and row.decisions[0]["info"]["pid"] == rerun != killed  # a fresh actor ran it
    assert row.success == episode_fns.expected_success(retried.spec)
    dead = by_key[doomed.key]
    assert len(set(_marks(tmp_path, doomed, 2))) == 2  # killed in the episode on two actors
    assert dead.failure.startswith("error: Ray actor failed") and "ActorDiedError" in dead.failure
    assert "actor died on each of 2 attempts" in dead.failure and "No Python traceback" in dead.error
    assert all(r.error is None for k, r in by_key.items() if k != doomed.key)


@pytest.mark.slow
def test_actors_are_recycled_every_k_episodes_and_reuse_their_env_between():
    jobs = make_protocol(robots=["panda"], tasks=["simple_stack"], policies=["nesy"], trials=7).jobs()
    rows, _ = _run(jobs, fn="episode_fns:scripted", actors=1, recycle_every=3)
    pids = [r.decisions[0]["info"]["pid"] for r in rows]
    assert [len(list(g)) for g in _runs(pids)] == [3, 3, 1]  # a fresh process every 3 episodes
    assert [r.decisions[0]["info"]["builds"] for r in rows] == [1] * 7  # each built its env once


def _runs(xs):
    from itertools import groupby

    return (list(g) for _, g in groupby(xs))


@pytest.mark.slow
def test_a_pool_run_resumes_on_ray_without_losing_or_repeating_an_episode(tmp_path):
    protocol = make_protocol()
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C in the 9th episode of an in-process run
        evaluate(protocol, tmp_path, workers=0, episode_fn=episode_fns.interrupt_on_call(9),
                 progress=False, report=False)
    assert len(_rows(tmp_path)) == 8
    resumed = evaluate(protocol, tmp_path, episode_fn="episode_fns:scripted", progress=False,
                       report=False, backend=RayBackend(RayOptions(actors=2)))
    assert resumed.skipped == 8 and resumed.ran == 16  # only the missing ones ran
    rows = _rows(tmp_path)
    assert sorted(r.key for r in rows) == sorted(j.key for j in protocol.jobs())
    assert all(r.error is None for r in rows)


@pytest.mark.slow
def test_ctrl_c_stops_a_ray_run_with_what_finished_stored_and_the_pool_resumes_it(tmp_path, monkeypatch):
    protocol = make_protocol()
    add = ResultStore.add

    def add_then_ctrl_c(store, row):  # the driver is interrupted right after its 8th row
        add(store, row)
        if len(store.rows()) == 8:
            raise KeyboardInterrupt

    monkeypatch.setattr(ResultStore, "add", add_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        evaluate(protocol, tmp_path, episode_fn="episode_fns:scripted", progress=False, report=False,
                 backend=RayBackend(RayOptions(actors=2)))
    monkeypatch.undo()
    assert not ray.is_initialized()  # shut down on the way out
    assert len(_rows(tmp_path)) == 8
    resumed = evaluate(protocol, tmp_path, workers=1, episode_fn="episode_fns:scripted",
                       progress=False, report=False)
    assert resumed.skipped == 8 and resumed.ran == 16
    assert sorted(r.key for r in _rows(tmp_path)) == sorted(j.key for j in protocol.jobs())
