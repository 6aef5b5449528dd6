"""Each skill on a simple scene, on each robot, checked against the simulator's ground truth.

The skills get the true poses as estimates (the oracle), so these tests check the motion,
not perception. Scenes: NeSySimpleStack with three primitive objects, none stacked, and
the goal objects A (pickable) and B (A fits on it) both well inside the workspace.
"""

import os

os.environ.setdefault("MS_ASSET_DIR", "/work/shared/maniskill_assets")
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")

import dataclasses  # noqa: E402
import json  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import nesy_maniskill  # noqa: E402,F401
from nesy_maniskill.jobs.bench.skills import main as bench_main  # noqa: E402
from nesy_maniskill.skills import Failure, SkillConfig, SkillLibrary  # noqa: E402
from nesy_maniskill.skills.oracle import true_estimates  # noqa: E402
from nesy_maniskill.skills.pick import grasp_angle  # noqa: E402
from nesy_maniskill.skills.push import scene_camera_xy  # noqa: E402
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, Moved, SymbolicAction  # noqa: E402
from nesy_maniskill.symbolic.atoms import On, Relation, diagonal_covariance  # noqa: E402
from nesy_maniskill.tasks.capture import SCENE_CAMERA, WRIST_CAMERA, CameraCapture  # noqa: E402

ROBOTS = ["panda", "ur5"]


class Scene:
    """One env per robot and a seed whose goal objects lie comfortably within reach."""

    def __init__(self, robot: str):
        self.env = gym.make(
            "NeSySimpleStack-v1", obs_mode="none", control_mode="pd_joint_pos", robot_uids=robot,
            object_set="primitive", num_objects=3, prestack_prob=0.0, sim_backend="cpu",
        )
        self.seed = next(s for s in range(100) if self._easy(s))

    def _easy(self, seed: int) -> bool:
        self.env.reset(seed=seed)
        u = self.env.unwrapped
        a, b = self.a_b()
        return all(abs(u.layout.by_name(n).position[1]) < 0.22 and u.layout.by_name(n).position[0] < 0.08 for n in (a, b))

    def a_b(self) -> tuple[str, str]:
        goal = self.env.unwrapped.goal  # On(A, B), On(B, C)
        return goal[0].args[0], goal[0].args[1]

    def reset(self) -> tuple[SkillLibrary, str, str]:
        self.env.reset(seed=self.seed)
        return SkillLibrary(self.env), *self.a_b()

    def pos(self, name: str) -> np.ndarray:
        return self.env.unwrapped.objects[name].pose.p[0].cpu().numpy()


@pytest.fixture(scope="module", params=ROBOTS)
def scene(request):
    s = Scene(request.param)
    yield s
    s.env.close()


def test_pick_lifts_the_object_into_the_grasp(scene):
    lib, a, _ = scene.reset()
    z0 = scene.pos(a)[2]
    est = true_estimates(scene.env)
    t0 = int(scene.env.unwrapped.elapsed_steps[0])
    result = lib.pick(a, est[a], est)
    out = result.outcome
    assert out.success, out
    assert result.moved == Moved(a)  # in the hand: moved, to no resting pose
    assert out.action == SymbolicAction(ActionKind.PICK, (a,)) and out.steps > 0 and out.seconds > 0
    assert int(scene.env.unwrapped.elapsed_steps[0]) - t0 == out.steps
    assert scene.pos(a)[2] - z0 > 0.05
    assert lib.driver.grasping(a) and scene.env.unwrapped.holding() == a
    felt = out.info["finger_width"]  # the fingers read about the object's width, closed and lifted
    assert felt["expected"] == pytest.approx(min(est[a].size[:2]), abs=0.002), felt
    assert abs(felt["closed"] - felt["expected"]) < 0.005 and abs(felt["lifted"] - felt["expected"]) < 0.005, felt
    again = lib.pick(a, est[a], est)
    assert not again.outcome.success and again.outcome.failure == Failure.ALREADY_HOLDING and again.outcome.steps == 0
    assert again.moved is None  # refused before the arm moved: nothing moved


def test_place_leaves_it_on_the_target(scene):
    lib, a, b = scene.reset()
    est = true_estimates(scene.env)
    assert lib.pick(a, est[a], est).outcome.success
    far = lib.place(a, at=(2.0, 0.0), obstacles=est)
    assert not far.outcome.success and far.outcome.failure == Failure.UNREACHABLE and far.outcome.steps == 0
    assert far.moved is None
    result = lib.execute(SymbolicAction(ActionKind.PLACE, (a, b)), est)
    out = result.outcome
    assert out.success, out
    lib.driver.wait(10)
    assert On(a, b) in scene.env.unwrapped.symbolic_state()
    assert lib.held is None and scene.env.unwrapped.holding() is None
    # The commanded resting pose, from the estimates alone: where the release was aimed,
    # come down onto b's estimated top, with the placement's execution covariance.
    rest = result.moved.resting
    assert result.moved.name == a and rest.name == a and rest.visibility == 0.0
    release = out.info["release"]
    np.testing.assert_allclose(rest.position[:2], release["xy"])
    assert rest.position[2] == pytest.approx(est[b].position[2] + est[b].size[2] / 2 + est[a].size[2] / 2)
    assert rest.yaw == release["yaw"] and rest.size == est[a].size
    np.testing.assert_allclose(rest.covariance_matrix, np.diag(np.square(SkillConfig().place_std)))
    assert np.linalg.norm(scene.pos(a) - np.asarray(rest.position)) < 0.01  # and the object rests there


def test_place_on_the_table_finds_a_free_spot(scene):
    lib, a, b = scene.reset()
    est = true_estimates(scene.env)
    assert lib.execute(SymbolicAction(ActionKind.PICK, (a,)), est).outcome.success
    before = scene.pos(a)
    result = lib.execute(SymbolicAction(ActionKind.PLACE, (a, TABLE)), true_estimates(scene.env))
    out = result.outcome
    assert out.success, out
    assert result.capture is None  # only look_closer renders
    rest = result.moved.resting
    np.testing.assert_allclose(rest.position, (*out.info["spot"], est[a].size[2] / 2), atol=1e-9)
    lib.driver.wait(10)
    u = scene.env.unwrapped
    assert not any(atom.args[0] == a for atom in u.symbolic_state().of(Relation.ON))
    lo, _ = u.object_boxes()
    assert lo[u.object_names.index(a), 2] < 0.01  # on the table
    assert not any(atom.args[0] == a for atom in u.symbolic_state().of(Relation.TOUCHING))
    assert np.linalg.norm(scene.pos(a)[:2] - before[:2]) < 0.5


def test_push_moves_the_object_along_the_direction(scene):
    lib, _, b = scene.reset()
    est = true_estimates(scene.env)
    start = scene.pos(b)
    direction = -start[:2] / np.linalg.norm(start[:2])  # towards the middle of the table
    result = lib.push(b, est[b], direction, 0.06, est)
    out = result.outcome
    assert out.success, out
    assert out.action == SymbolicAction(ActionKind.PUSH_OBSTACLE, (b, TABLE))
    lib.driver.wait(5)
    moved = scene.pos(b)[:2] - start[:2]
    assert moved @ direction > 0.02
    assert abs(scene.pos(b)[2] - start[2]) < 0.01  # slid, not tipped or lifted
    rest = result.moved.resting  # commanded: the estimate slid by the push's distance
    np.testing.assert_allclose(rest.position, (*(np.asarray(est[b].position[:2]) + 0.06 * direction), est[b].position[2]))
    assert np.linalg.norm(scene.pos(b)[:2] - np.asarray(rest.position[:2])) < 0.03


def test_push_obstacle_moves_it_sideways_off_the_cameras_line(scene):
    lib, a, b = scene.reset()
    est = true_estimates(scene.env)
    start = scene.pos(b)
    out = lib.execute(SymbolicAction(ActionKind.PUSH_OBSTACLE, (b, a)), est).outcome
    assert out.success, out
    lib.driver.wait(5)
    ray = scene.pos(a)[:2] - scene_camera_xy(lib.arm)
    normal = np.array([-ray[1], ray[0]]) / np.linalg.norm(ray)
    moved = scene.pos(b)[:2] - start[:2]
    assert abs(moved @ normal) > 0.02


@pytest.mark.slow  # the first render of a scene compiles its shaders (tens of seconds on CPU)
def test_look_closer_sees_the_object_bigger_than_the_scene_camera(scene):
    lib, a, _ = scene.reset()
    u = scene.env.unwrapped
    seg_id = u.object_segmentation_ids()[a]
    before = u.capture((SCENE_CAMERA,))[SCENE_CAMERA].segmentation
    est = true_estimates(scene.env)
    result = lib.execute(SymbolicAction(ActionKind.LOOK_CLOSER, (a,)), est)
    assert result.outcome.success, result.outcome
    cap = result.capture
    assert isinstance(cap, CameraCapture) and cap.camera == WRIST_CAMERA
    assert not any(isinstance(v, np.ndarray | CameraCapture) for v in result.outcome.info.values())
    wrist = int((cap.segmentation == seg_id).sum())
    far = int((before == seg_id).sum())
    assert wrist > far > 0
    # the camera really was above the object, looking down at it (obliquely, from the
    # robot's side), and took in all of it: none of its pixels on the image's border
    cam = cap.cam2world
    ray = scene.pos(a) - cam[:3, 3]
    assert cam[:3, 2] @ ray / np.linalg.norm(ray) > np.cos(np.radians(5))  # OpenCV z: the optical axis
    assert cam[2, 3] > scene.pos(a)[2] + 0.1 and cam[2, 2] < -0.5
    base = lib.arm.planner.base_pose.p[:2]
    assert np.linalg.norm(cam[:2, 3] - base) < np.linalg.norm(scene.pos(a)[:2] - base)
    seen = cap.segmentation == seg_id
    assert not (seen[0].any() or seen[-1].any() or seen[:, 0].any() or seen[:, -1].any())


def with_std(estimates, std_xy, std_yaw=0.01):
    """The estimates with a stated covariance (the oracle's true poses state none)."""
    cov = diagonal_covariance(std_xy, std_xy, 0.001, std_yaw)
    return {n: dataclasses.replace(e, covariance=cov) for n, e in estimates.items()}


def test_success_probability_weighs_picks_and_places_by_the_covariance(scene):
    lib, a, b = scene.reset()
    pick_a, place_ab = SymbolicAction(ActionKind.PICK, (a,)), SymbolicAction(ActionKind.PLACE, (a, b))
    sure, vague = with_std(true_estimates(scene.env), 0.0005), with_std(true_estimates(scene.env), 0.02)
    assert lib.success_probability(pick_a, sure) > 0.99
    assert lib.success_probability(pick_a, vague) < 0.9
    assert lib.success_probability(pick_a, true_estimates(scene.env)) is None  # no covariance stated
    assert lib.success_probability(place_ab, sure) > 0.99 > lib.success_probability(place_ab, vague)
    assert lib.success_probability(SymbolicAction(ActionKind.LOOK_CLOSER, (a,)), sure) is None
    assert lib.success_probability(SymbolicAction(ActionKind.PLACE, (a, TABLE)), sure) is None
    out = lib.pick(a, sure[a], sure).outcome  # no refiner: no pick looks, whatever its odds
    assert out.success and out.info["grasp_p"] > 0.99 and "refine" not in out.info
    # held: the grasp's own in-hand error (along the finger faces only) weighs the place
    held = lib.success_probability(place_ab, sure)
    assert held > 0.99 and lib.held.in_hand_var == pytest.approx(0.0005**2)


@pytest.mark.slow  # renders the wrist camera (its first render compiles shaders)
def test_a_pick_off_by_2cm_looks_first_and_grasps_where_a_blind_one_misses(scene):
    lib, a, _ = scene.reset()
    truth = with_std(true_estimates(scene.env), 0.015)
    angle = grasp_angle(lib.arm, truth[a])
    shifted = np.asarray(truth[a].position) + 0.02 * np.array([np.cos(angle), np.sin(angle), 0.0])
    off = {**truth, a: dataclasses.replace(truth[a], position=tuple(shifted))}
    views = []

    def refiner(capture):  # stands in for perception: the wrist view in, the true estimates out
        views.append(capture)
        return with_std(true_estimates(scene.env), 0.001)

    blind = SkillLibrary(scene.env, config=SkillConfig(refine="never"), refiner=refiner).pick(a, off[a], off).outcome
    assert not blind.success and "refine" not in blind.info and not views
    scene.env.reset(seed=scene.seed)
    result = SkillLibrary(scene.env, refiner=refiner).pick(a, off[a], off)
    out = result.outcome
    assert out.success, out
    assert scene.env.unwrapped.holding() == a
    (view,) = views
    assert view.camera == WRIST_CAMERA
    assert (view.segmentation == scene.env.unwrapped.object_segmentation_ids()[a]).sum() > 0  # it saw the object
    record = out.info["refine"]
    assert record["p_before"] == out.info["grasp_p"] < SkillConfig().refine_below < record["p_after"]
    np.testing.assert_allclose(record["before"]["pose"][:3], shifted)
    np.testing.assert_allclose(record["after"]["pose"][:3], truth[a].position, atol=0.005)
    np.testing.assert_allclose(record["view"], view.cam2world)
    json.dumps(record)  # plain lists, for the stored decision
    assert result.capture is None  # the view went to the refiner, not to the runner


@pytest.mark.slow  # renders the wrist camera
def test_a_missed_grasp_feels_nothing_and_looks_where_the_object_lies(scene):
    lib, a, _ = scene.reset()
    truth = with_std(true_estimates(scene.env), 0.001)
    angle = grasp_angle(lib.arm, truth[a])
    beside = np.asarray(truth[a].position) + 0.065 * np.array([-np.sin(angle), np.cos(angle), 0.0])  # along the fingers
    off = {**truth, a: dataclasses.replace(truth[a], position=tuple(beside))}
    calls = []
    lib = SkillLibrary(scene.env, refiner=lambda capture: calls.append(capture) or {})
    result = lib.pick(a, off[a], off)
    out = result.outcome
    assert out.failure == Failure.GRASP_MISSED, out
    assert not calls and "refine" not in out.info  # sure of its (wrong) estimate: no look first
    felt = out.info["finger_width"]
    assert felt["closed"] < felt["expected"] - SkillConfig().feel_tol and "lifted" not in felt
    view = result.capture  # the wrist view after the miss, for perception's next belief
    assert view.camera == WRIST_CAMERA
    assert (view.segmentation == scene.env.unwrapped.object_segmentation_ids()[a]).sum() > 0
    np.testing.assert_allclose(out.info["missed_view"], view.cam2world)


def test_unreachable_and_misuse_are_results_or_clear_errors(scene):
    lib, a, b = scene.reset()
    est = true_estimates(scene.env)
    far = dataclasses.replace(est[a], position=(2.0, 0.0, est[a].position[2]))
    out = lib.pick(a, far, est).outcome
    assert not out.success and out.failure == Failure.UNREACHABLE and out.steps == 0
    # within the coarse reach bound, so inverse kinematics has to find out
    off_table = dataclasses.replace(est[a], position=(0.38, 0.3, est[a].position[2]))
    out = lib.pick(a, off_table, est).outcome
    assert not out.success and out.failure == Failure.UNREACHABLE and out.steps == 0, out
    wide = dataclasses.replace(est[a], size=(0.12, 0.12, est[a].size[2]))
    assert lib.pick(a, wide, est).outcome.failure == Failure.TOO_WIDE
    assert lib.place(a, on=est[b], obstacles=est).outcome.failure == Failure.NOT_HOLDING
    assert lib.execute(SymbolicAction(ActionKind.PLACE, (a, TABLE)), est).outcome.failure == Failure.NOT_HOLDING
    with pytest.raises(ValueError, match="no estimate"):
        lib.execute(SymbolicAction(ActionKind.PICK, ("nope",)), est)
    with pytest.raises(ValueError, match="exactly one"):
        lib.place(a, obstacles=est)


def test_stepping_through_env_step_works_too(scene):
    """The slow path (every step through ``env.step``, e.g. for a recorder) picks as well."""
    scene.env.reset(seed=scene.seed)
    lib = SkillLibrary(scene.env, config=SkillConfig(step_through_env=True, park=False))
    a, _ = scene.a_b()
    est = true_estimates(scene.env)
    out = lib.pick(a, est[a], est).outcome
    assert out.success, out
    assert scene.env.unwrapped.holding() == a


def test_skills_need_joint_position_control():
    env = gym.make("NeSySimpleStack-v1", obs_mode="none", control_mode="pd_ee_delta_pose", robot_uids="panda",
                   object_set="primitive", sim_backend="cpu")
    with pytest.raises(ValueError, match="pd_joint_pos"):
        SkillLibrary(env)
    env.close()


def test_the_look_before_a_grasp_is_one_of_three_settings():
    assert SkillConfig().refine == "auto"
    with pytest.raises(ValueError, match="refine must be one of"):
        SkillConfig(refine="sometimes")
    with pytest.raises(ValueError, match="probability"):
        SkillConfig(refine_below=1.5)


@pytest.mark.slow
def test_benchmark_writes_its_table_as_json(tmp_path, capsys):
    path = tmp_path / "skills.json"
    assert bench_main(["--seeds", "1", "--robots", "panda", "--tasks", "simple_stack",
                       "--object-set", "primitive", "--json", str(path)]) == 0
    assert "simple_stack" in capsys.readouterr().out
    rows = json.loads(path.read_text())["tasks"]  # per task; "rows" are per action kind
    assert len(rows) == 1
    row = rows[0]
    assert row["robot"] == "panda" and row["task"] == "simple_stack" and row["episodes"] == 1
    for key in ("task_success", "pick_success", "place_success"):
        assert 0.0 <= row[key] <= 1.0
    assert row["sec_per_skill"] > 0 and isinstance(row["failures"], dict)
    with pytest.raises(SystemExit):
        bench_main(["--robots", "kuka"])


def test_a_rocking_tower_that_will_stand_is_scored_standing():
    """Scoring waits (up to 15 s, the arm still) until a just-built tower is at rest: a top
    block set spinning on its support is not static at first, and scores success once it settles."""
    env = gym.make("NeSySimpleStack-v1", robot_uids="panda", obs_mode="none", object_set="primitive",
                   num_objects=3, control_mode=SkillLibrary.CONTROL_MODE, goal_template="On(A,B)")
    env.reset(seed=0)
    base = env.unwrapped
    (goal,) = base.goal
    top, bottom = goal.args
    lo, hi = base.object_boxes()
    i, j = base.object_names.index(top), base.object_names.index(bottom)
    below = base.objects[bottom].pose.p[0].numpy()
    import torch
    from mani_skill.utils.structs.pose import Pose

    z = float(hi[j][2] + (hi[i][2] - lo[i][2]) / 2 + 0.002)
    base.objects[top].set_pose(Pose.create_from_pq(p=torch.tensor([[below[0], below[1], z]]),
                                                   q=torch.tensor([[1.0, 0.0, 0.0, 0.0]])))
    base.objects[top].set_angular_velocity(torch.tensor([[0.0, 0.0, 3.0]]))
    lib = SkillLibrary(env)
    assert not bool(base.evaluate()["objects_static"][0])
    scored = lib.settle_and_evaluate()
    assert bool(scored["success"][0]), scored
    env.close()
