"""Motion planning without a simulator: the seeded RRTConnect on a toy problem, and the
Panda's planner (mplib's model and collision world) around and against box obstacles."""

import os

os.environ.setdefault("MS_ASSET_DIR", "/work/shared/maniskill_assets")
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import sapien  # noqa: E402

from nesy_maniskill.seeding import derive_rng  # noqa: E402
from nesy_maniskill.skills.geometry import Box, top_down_quat  # noqa: E402
from nesy_maniskill.skills.motion import PLANNING_TIMEOUT, TABLE, UNREACHABLE, ArmPlanner, RRTBudget  # noqa: E402
from nesy_maniskill.skills.robots import robot_config  # noqa: E402
from nesy_maniskill.skills.rrt import RRTSettings, rrt_connect  # noqa: E402
from nesy_maniskill.tasks.robots.panda import OBSERVE_QPOS  # noqa: E402
from nesy_maniskill.tasks.robots.stand import ROBOT_BASE_POSE  # noqa: E402

# ---------------------------------------------------------------- the planner alone
LO, HI = np.zeros(2), np.ones(2)


def wall(q: np.ndarray) -> bool:
    """Free outside a wall across the middle of the unit square, with a gap at the top."""
    return not (0.45 < q[0] < 0.55 and q[1] < 0.8)


def dense_free(path: np.ndarray, valid, step: float = 0.002) -> bool:
    return all(valid(a + (b - a) * t) for a, b in zip(path[:-1], path[1:], strict=True)
               for t in np.linspace(0, 1, int(np.ceil(np.max(np.abs(b - a)) / step)) + 1))


def toy(seed: int, samples: int = 2000):
    return rrt_connect(np.array([0.1, 0.1]), [np.array([0.9, 0.1])], LO, HI, wall, derive_rng(seed, "toy"), samples,
                       RRTSettings(step=0.1, resolution=0.005))


def test_rrt_finds_a_path_through_the_gap_and_every_edge_is_free():
    res = toy(0)
    assert res.path is not None and 0 < res.samples <= 2000
    assert np.allclose(res.path[0], [0.1, 0.1]) and np.allclose(res.path[-1], [0.9, 0.1])
    assert max(q[1] for q in res.path) > 0.8  # over the wall, not through it
    assert dense_free(res.path, wall)


def test_rrt_is_repeatable_for_a_seed_and_varies_across_seeds():
    first, again = toy(3), toy(3)
    assert np.array_equal(first.path, again.path) and first.samples == again.samples and first.checks == again.checks
    others = [toy(s).path for s in (4, 5, 6)]
    assert any(len(p) != len(first.path) or not np.array_equal(p, first.path) for p in others)


def test_rrt_spends_exactly_its_sample_budget_when_there_is_no_path():
    def boxed_in(q):  # the goal sits in a closed box
        return not (0.7 < q[0] < 0.95 and 0.05 < q[1] < 0.3) or (0.8 < q[0] < 0.85 and 0.15 < q[1] < 0.2)

    res = rrt_connect(np.array([0.1, 0.1]), [np.array([0.825, 0.175])], LO, HI, boxed_in, derive_rng(0, "toy"), 150,
                      RRTSettings(step=0.1, resolution=0.005))
    assert res.path is None and res.samples == 150 and res.checks > 150


def test_a_goal_in_sight_is_a_single_edge():
    res = rrt_connect(np.array([0.1, 0.9]), [np.array([0.9, 0.9])], LO, HI, wall, derive_rng(0, "toy"), 10)
    assert res.samples == 0 and len(res.path) == 2


# ---------------------------------------------------------------- the Panda's planner
START = np.asarray(OBSERVE_QPOS[:7])
GOAL = sapien.Pose([0.05, 0.2, 0.1], top_down_quat(0.0))
WALL = Box((-0.1, 0.05, 0.15), (0.3, 0.04, 0.3))  # between the tucked hand and GOAL


def panda(seed: int = 0, **kw) -> ArmPlanner:
    return ArmPlanner(robot_config("panda"), [], [], ROBOT_BASE_POSE, 0.05, seed=seed, **kw)


def test_the_planner_goes_around_a_box_the_straight_line_hits():
    p = panda()
    p.set_obstacles({"wall": WALL})
    assert p.cartesian(START, GOAL) is None and p.last_blockers == {"wall"}
    res = p.to_pose(START, GOAL)
    assert res.ok and res.trajectory.method == "rrt"
    assert not any(p._collides(q) for q in res.trajectory.positions)
    end = p.tcp_pose(res.trajectory.final)
    assert np.linalg.norm(end.p - GOAL.p) < 1e-3


def test_planning_is_repeatable_for_a_seed():
    paths = []
    for seed in (7, 7, 8):
        p = panda(seed)
        p.set_obstacles({"wall": WALL})
        p.to_pose(START, sapien.Pose([0.1, -0.2, 0.2], top_down_quat(0.5)))  # an earlier call: the counter moves on
        paths.append(p.to_pose(START, GOAL).trajectory.positions)
    assert np.array_equal(paths[0], paths[1])
    assert paths[2].shape != paths[0].shape or not np.array_equal(paths[2], paths[0])


def test_a_blocked_goal_names_the_obstacle():
    p = panda()
    p.set_obstacles({"block": Box((0.05, 0.2, 0.1), (0.06, 0.06, 0.2)), "elsewhere": Box((0.1, -0.3, 0.05), (0.05, 0.05, 0.1))})
    res = p.to_pose(START, GOAL)
    assert res.failure == UNREACHABLE and res.blockers == {"block"} and "collide with block" in res.detail


def test_out_of_reach_and_start_in_collision_say_so():
    p = panda()
    far = p.to_pose(START, sapien.Pose([0.9, 0.2, 0.1], top_down_quat(0.0)))
    assert far.failure == UNREACHABLE and not far.blockers and "reaches" in far.detail
    p.set_obstacles({"wall": WALL})
    goals = p.ik(GOAL, START)
    p.set_obstacles({"on_arm": Box(tuple(p.tcp_pose(START).p), (0.05, 0.05, 0.05)), "wall": WALL})
    res = p.rrt_to_qpos(START, goals)
    assert res.failure == PLANNING_TIMEOUT and res.blockers == {"on_arm"} and "start collides with on_arm" in res.detail


def test_a_timeout_retries_with_a_larger_budget_and_a_fresh_stream_before_it_reports(monkeypatch):
    import nesy_maniskill.skills.motion as motion
    from nesy_maniskill.skills.rrt import RRTResult

    tries = []

    def no_path(start, goals, lower, upper, valid, rng, max_samples):
        tries.append((max_samples, rng.integers(2**62)))
        return RRTResult(None, max_samples, 0)

    monkeypatch.setattr(motion, "rrt_connect", no_path)
    p = panda(budget=RRTBudget(samples=5, tries=3, growth=2))
    res = p.rrt_to_qpos(START, p.ik(GOAL, START))
    assert res.failure == PLANNING_TIMEOUT and "5+10+20 samples" in res.detail
    assert [t[0] for t in tries] == [5, 10, 20] and len({t[1] for t in tries}) == 3


def test_the_world_keeps_unchanged_boxes_and_reuses_built_ones(monkeypatch):
    p = panda()
    boxes = {"a": Box((0.0, 0.2, 0.05), (0.05, 0.05, 0.1)), "b": Box((0.0, -0.2, 0.05), (0.05, 0.05, 0.1))}
    p.set_obstacles(boxes)
    calls = []
    set_object = p.planner.set_normal_object
    monkeypatch.setattr(p.planner, "set_normal_object", lambda n, o: (calls.append((n, o)), set_object(n, o)))
    p.set_obstacles(dict(boxes))
    assert calls == []
    p.set_obstacles({**boxes, "b": Box((0.0, -0.25, 0.05), (0.05, 0.05, 0.1))})
    assert [n for n, _ in calls] == ["b"]
    with p.ignoring(["a", TABLE]):
        assert sorted(p.world.get_normal_object_names()) == ["b"]
    assert sorted(p.world.get_normal_object_names()) == sorted(["a", "b", TABLE])
    calls.clear()
    for _ in range(2):
        with p.tight(0.0):
            pass
    assert [n for n, _ in calls] == ["a", "b"] * 4  # in, out, in, out: the table has no margin to change
    assert calls[4][1] is calls[0][1] and calls[6][1] is calls[2][1]  # built once per margin, then reused


@pytest.mark.parametrize("samples,tries,growth", [(0, 1, 1), (1, 0, 1), (1, 1, 0)])
def test_a_budget_must_be_positive(samples, tries, growth):
    with pytest.raises(ValueError):
        RRTBudget(samples, tries, growth)
