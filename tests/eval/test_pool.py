from collections import Counter

import episode_fns
import pytest
from episode_fns import make_protocol

from nesy_maniskill.eval.evaluate import evaluate
from nesy_maniskill.eval.pool import JobGroups, resolve_episode_fn
from nesy_maniskill.eval.store import DB_NAME, ResultStore


def test_groups_spread_workers_then_keep_them_on_their_cell(protocol):
    groups = JobGroups(protocol.jobs())
    first = groups.take(None)
    second = groups.take(None)
    assert (first.spec.task, first.spec.robot) != (second.spec.task, second.spec.robot)
    cell = (first.spec.task, first.spec.robot)
    follow = [groups.take(cell) for _ in range(5)]
    assert all((j.spec.task, j.spec.robot) == cell for j in follow)
    assert [j.key for j in [first, *follow]] == [j.key for j in protocol.jobs()[:6]]  # protocol order
    nxt = groups.take(cell)  # its cell is done: move to the cell no worker holds
    held = {(second.spec.task, second.spec.robot), cell}
    assert (nxt.spec.task, nxt.spec.robot) not in held


def test_resolve_episode_fn():
    assert resolve_episode_fn("episode_fns:scripted") is episode_fns.scripted
    with pytest.raises(ValueError, match="module:function"):
        resolve_episode_fn("episode_fns.scripted")


@pytest.mark.slow
def test_worker_pool_survives_exceptions_and_dying_workers(tmp_path):
    protocol = make_protocol(workers=2)
    result = evaluate(protocol, tmp_path, episode_fn="episode_fns:crash_or_die", progress=False, report=False)
    with ResultStore(tmp_path / DB_NAME) as store:
        rows = store.rows()
    assert len(rows) == 24 and result.ran == 24
    errors = {(r.task, r.robot, r.policy, r.seed): r for r in rows if r.error is not None}
    assert set(errors) == {
        ("simple_stack", "panda", "nesy", 1), ("clear_stack", "panda", "nesy", 1),  # raised
        ("simple_stack", "ur5", "nesy", 2), ("clear_stack", "ur5", "nesy", 2),  # worker died
    }
    raised = errors[("simple_stack", "panda", "nesy", 1)]
    assert "RuntimeError: scripted crash" in raised.error and "Traceback" in raised.error
    died = errors[("simple_stack", "ur5", "nesy", 2)]
    assert died.failure.startswith("error: worker process") and "exit code 3" in died.failure
    ok = [r for r in rows if r.error is None]
    assert all(r.success == episode_fns.expected_success(_spec(protocol, r)) for r in ok)
    # each worker process built each cell's env once per stretch it spent on that cell
    builds = Counter((r.decisions[0]["info"]["pid"], r.decisions[0]["info"]["builds"]) for r in ok)
    assert len({pid for pid, _ in builds}) >= 3  # two workers, plus replacements for the dead ones
    assert max(builds.values()) >= 4  # a worker reused one env over several episodes


def _spec(protocol, row):
    return next(j.spec for j in protocol.jobs() if j.key == row.key)
