"""The perception benchmark end to end on a few scenes of the shared env."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nesy_maniskill.jobs.bench import perception as bench
from nesy_maniskill.jobs.bench.perception_scenes import Scene
from nesy_maniskill.symbolic.atoms import (
    GroundAtom,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.calibration import ece
from nesy_maniskill.symbolic.labels import paired_arrays, truth_arrays

ENTRY_KEYS = {
    "overall",
    "per_relation",
    "per_object_count",
    "ece",
    "mce",
    "brier",
    "ece_before_calibration",
    "mrf_energy_decrease",
    "ms_per_translation",
    "identity_accuracy",
    "privileged",
    "geometry",
    "wrist",
    "wrist_pregrasp",
}


def test_bench_writes_the_documented_layout(primitive_env, tmp_path, capsys):
    path = tmp_path / "perception.json"
    argv = [
        "--scenes",
        "2",
        "--translators",
        "geometric,oracle",
        "--task",
        "simple_stack",
        "--json",
        str(path),
    ]
    assert bench.main(argv, envs={"simple_stack": primitive_env}) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "geometric" in out
    data = json.loads(path.read_text())
    assert set(data["translators"]) == {"geometric", "oracle"}
    for entry in data["translators"].values():
        assert set(entry) == ENTRY_KEYS
        assert set(entry["per_relation"]) == {"On", "LeftOf", "CloseTo", "Clear", "Touching"}
        assert set(entry["per_object_count"]) == {"3-4", "5-6", "7-10"}
        for scores in [
            entry["overall"],
            *entry["per_relation"].values(),
            *entry["per_object_count"].values(),
        ]:
            assert set(scores) == {"precision", "recall", "f1"}
            assert all(0.0 <= v <= 1.0 for v in scores.values())
        assert entry["ms_per_translation"] > 0
    assert data["settings"]["sensor"] == "ideal" and data["settings"]["domain_randomization"] is False
    oracle = data["translators"]["oracle"]
    assert oracle["privileged"] is True and oracle["identity_accuracy"] == 1.0
    assert "sensor ideal" in out
    assert oracle["overall"]["f1"] == 1.0 and oracle["ece"] < 1e-3
    assert data["extras"]["oracle"]["position_error_m"]["mean"] < 1e-4
    for entry in data["translators"].values():
        g = entry["geometry"]
        assert set(g) == {"position_error_m", "visible_position_error_m", "yaw_error_deg", "size_error_m",
                          "coverage_95", "n_with_covariance"}
        assert {"median", "p90", "max", "within_1cm"} <= set(g["position_error_m"])
        assert 0.0 <= g["coverage_95"] <= 1.0 and g["n_with_covariance"] == g["position_error_m"]["n"]
    geo = data["translators"]["oracle"]["geometry"]
    assert geo["position_error_m"]["max"] < 1e-4 and geo["size_error_m"]["median"] < 1e-6
    assert geo["yaw_error_deg"]["median"] < 0.1
    assert "cov95" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--translators", "geometric,magic"], "unknown translator"),
        (["--calibration-split", "1.0"], "calibration-split"),
        (["--scenes", "1"], "at least 2"),
        (["--sensor", "lidar"], "invalid choice"),
    ],
)
def test_bench_refuses_bad_flags(argv, message, capsys):
    with pytest.raises(SystemExit):
        bench.main(argv)
    assert message in capsys.readouterr().err


def test_scene_seeds_work_for_any_root_seed():
    """``bench perception --seed 777000`` died: 1e6 * (seed + 1) + counter passed 2**32."""
    from nesy_maniskill.jobs.bench.perception_scenes import scene_seed
    from nesy_maniskill.seeding import RESET_SEED_LIMIT

    for root in (0, 777000, 2**32, 2**40):
        seeds = [scene_seed(root, counter) for counter in range(1, 200)]
        assert all(0 <= s < RESET_SEED_LIMIT for s in seeds)
        assert len(set(seeds)) == len(seeds)
    assert scene_seed(777000, 1) != scene_seed(777001, 1)


def _thresholded_scenes(count: int, seed: int):
    """Scenes whose translator output is one symbolic state (0/1) with a few atoms flipped."""
    rng = np.random.default_rng(seed)
    objects = ("o0", "o1", "o2", "o3")
    scenes = []
    for _ in range(count):
        truth = SymbolicState.from_atoms(objects, [GroundAtom(Relation.ON, ("o0", "o1")), GroundAtom(Relation.CLEAR, ("o0",)),
                                                   GroundAtom(Relation.CLEAR, ("o2",)), GroundAtom(Relation.CLEAR, ("o3",))])
        probs = {}
        for rel, arr in truth_arrays(truth).items():
            flip = rng.random(arr.shape) < 0.1
            if arr.ndim == 2:
                np.fill_diagonal(flip, False)
            probs[rel] = np.where(flip, ~arr, arr).astype(np.float64)
        belief = ProbabilisticSymbolicState(objects, probs)
        scenes.append(Scene("3-4", truth, {"t": belief}, {"t": 1.0}, {"t": []}, {"t": (0, 0)}))
    return scenes


def test_a_thresholded_translator_is_scored_as_it_is():
    """A baseline's symbolic state gets no fitted calibration, thresholds or MRF in the
    bench: its ECE is that of its 0/1 truths, and the MRF did nothing."""
    val, test = _thresholded_scenes(20, 0), _thresholded_scenes(30, 1)
    entry, extras = bench.evaluate("t", val, test, use_mrf=True, privileged=False, thresholded=True)
    data = paired_arrays([s.raw["t"] for s in test], [s.truth for s in test])
    p = np.concatenate([p for p, _ in data.values()])
    y = np.concatenate([y for _, y in data.values()])
    assert entry["ece"] == pytest.approx(ece(p, y)) and entry["ece"] == entry["ece_before_calibration"]
    assert entry["mrf_energy_decrease"] == 0.0 and extras["thresholds"] == {r: 0.5 for r in extras["thresholds"]}
    calibrated, _ = bench.evaluate("t", val, test, use_mrf=True, privileged=False, thresholded=False)
    assert calibrated["ece"] != pytest.approx(entry["ece"])  # the default path does fit a calibration


def test_seen_atoms_are_those_about_the_target_among_objects_with_an_estimate():
    """A wrist view aimed at o0 that also saw o1 but not o2: Clear(o0) and, per binary
    relation, (o0, o1) and (o1, o0); nothing when o0 itself got no estimate."""
    from nesy_maniskill.jobs.bench.perception_scenes import seen_atoms
    from nesy_maniskill.symbolic.atoms import RELATIONS, ObjectEstimate

    objects = ("o0", "o1", "o2")
    truth = SymbolicState.from_atoms(objects, [GroundAtom(Relation.ON, ("o0", "o1")), GroundAtom(Relation.CLEAR, ("o0",))])
    probs = {rel: np.full((3,) if rel.arity == 1 else (3, 3), 0.25) for rel in RELATIONS}
    probs[Relation.ON][0, 1] = 0.9
    estimates = {n: ObjectEstimate(n, (0.0, 0.0, 0.0), (0.05, 0.05, 0.05)) for n in ("o0", "o1")}
    belief = ProbabilisticSymbolicState(objects, probs, estimates)
    p, y = seen_atoms(belief, truth, "o0")
    binary = sum(rel.arity == 2 for rel in RELATIONS)
    assert p.shape == y.shape == (1 + 2 * binary,)
    assert y.sum() == 2 and sorted(p[y]) == [0.25, 0.9]  # Clear(o0) and On(o0, o1)
    p, y = seen_atoms(belief, truth, "o2")
    assert p.size == y.size == 0


def test_wrist_views_are_taken_where_look_closer_looks_and_scored_apart(tmp_path):
    """``--wrist 1``: one object per scene seen by the wrist camera from where look_closer
    looks (the arm set there and back, nothing else moved) and from the pre-grasp
    pose, its estimates scored under ``translators.NAME.wrist`` and ``wrist_pregrasp``."""
    import gymnasium as gym

    from nesy_maniskill.jobs.bench.perception_wrist import WristViewer
    from nesy_maniskill.skills.config import SkillConfig
    from nesy_maniskill.skills.geometry import Box, half_view_angle, viewpoints
    from nesy_maniskill.skills.oracle import true_estimates

    env = gym.make("NeSySimpleStack-v1", obs_mode="none", object_set="primitive", num_objects=(3, 10),
                   control_mode="pd_joint_pos")
    try:
        env.reset(seed=0)
        base = env.unwrapped
        before, poses = base.agent.robot.get_qpos().clone(), base.object_poses()
        viewer = WristViewer(env)
        view = viewer.capture(base.object_names[0])
        lo, hi = base.object_boxes()
        centre = (lo[0] + hi[0]) / 2
        arm, cfg = viewer.library.arm, SkillConfig()
        box = Box.from_estimate(true_estimates(env)[base.object_names[0]])
        looks = viewpoints(box, arm.planner.base_pose.p[:2] - box.xy, half_view_angle(view.intrinsics, 224, 224),
                           cfg.view_height, cfg.view_tilts, fill=cfg.view_fill)
        assert min(np.linalg.norm(view.cam2world[:3, 3] - look.eye) for look in looks) < 2e-3
        ray = centre - view.cam2world[:3, 3]
        assert view.cam2world[:3, 2] @ ray / np.linalg.norm(ray) > np.cos(np.radians(1))  # looking at its centre
        assert bool((base.agent.robot.get_qpos() == before).all())
        assert all(np.allclose(poses[n], p) for n, p in base.object_poses().items())
        path = tmp_path / "wrist.json"
        argv = ["--scenes", "2", "--translators", "geometric,oracle", "--task", "simple_stack", "--wrist", "1",
                "--json", str(path)]
        assert bench.main(argv, envs={"simple_stack": env}) == 0
    finally:
        env.close()
    data = json.loads(path.read_text())
    oracle, geometric = data["translators"]["oracle"]["wrist"], data["translators"]["geometric"]["wrist"]
    assert oracle["position_error_m"]["n"] >= 4 and oracle["position_error_m"]["max"] < 1e-4
    assert geometric["position_error_m"]["n"] >= 4 and geometric["position_error_m"]["median"] > 0.0
    assert data["translators"]["oracle"]["wrist_pregrasp"]["position_error_m"]["n"] >= 1  # graspable, reachable ones
    assert oracle["ms_per_view"] > 0 and oracle["seen_atoms"]["f1"] == 1.0 and oracle["seen_atoms"]["n"] >= 4
