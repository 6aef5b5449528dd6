"""The geometric translator on rendered scenes built by hand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nesy_maniskill.perception import GeometricTranslator, SensorNoise, capture_frame
from nesy_maniskill.perception.geometry import depth_noise_std
from nesy_maniskill.symbolic.atoms import Clear, CloseTo, LeftOf, On, Relation, Touching


def _true_centres(env) -> dict[str, np.ndarray]:
    lo, hi = env.unwrapped.object_boxes()
    return dict(zip(env.unwrapped.object_names, (lo + hi) / 2, strict=True))


@pytest.fixture(scope="module")
def stack(primitive_env, stack_scene_builder):
    scene = stack_scene_builder(primitive_env, seed=3)
    frame = capture_frame(primitive_env)
    translator = GeometricTranslator()
    belief = translator.translate(frame)
    return scene, frame, translator, belief, primitive_env.unwrapped.symbolic_state()


def test_frame_has_no_simulator_handle(stack):
    _, frame, translator, _, _ = stack
    assert frame.env is None and not translator.reads_simulator


def test_recovers_the_stack(stack):
    scene, _, _, belief, truth = stack
    assert On(scene.top, scene.base) in truth  # the hand-built scene is what we meant
    assert belief[On(scene.top, scene.base)] > 0.9
    assert belief[Touching(scene.top, scene.base)] > 0.9
    assert belief[Clear(scene.base)] < 0.1
    assert belief[Clear(scene.top)] > 0.9
    assert belief[On(scene.base, scene.top)] < 0.1
    for a, b in [(scene.far, scene.base), (scene.base, scene.far), (scene.far, scene.top)]:
        assert belief[On(a, b)] < 0.1, (a, b)
        assert belief[Touching(a, b)] < 0.1, (a, b)
    # the stack stands at y = 0.10, the far object at y = -0.25
    assert belief[LeftOf(scene.base, scene.far)] > 0.9
    assert belief[LeftOf(scene.far, scene.base)] < 0.1
    assert belief[CloseTo(scene.base, scene.far)] < 0.1


def test_agrees_with_ground_truth_on_seen_objects(stack):
    scene, _, _, belief, truth = stack
    seen = [scene.top, scene.base, scene.far]
    for atom, p in belief.items():
        if set(atom.args) <= set(seen):
            assert (p > 0.5) == (atom in truth), (atom, p)


def test_positions_within_two_centimetres(stack, primitive_env):
    scene, frame, translator, belief, _ = stack
    true = _true_centres(primitive_env)
    for name in (scene.top, scene.base, scene.far):
        est = belief.estimates[name]
        # the base's top face is partly covered by the object on it
        assert est.visibility > (0.75 if name == scene.base else 0.9), (name, est.visibility)
        assert np.linalg.norm(np.asarray(est.position) - true[name]) < 0.02, name
        spec = primitive_env.unwrapped.object_specs[name]
        assert sorted(est.size[:2]) == pytest.approx(sorted(spec.size[:2]), abs=0.015)
        assert est.size[2] == pytest.approx(spec.size[2], abs=0.01)
    obs = translator.observe(frame)
    camera = frame.cam2world[:3, 3]
    for name in (scene.top, scene.base, scene.far):
        # the covariance is the box stds', and the unseen far side along the view
        cov = belief.estimates[name].covariance_matrix
        o = obs[name]
        u = (np.asarray(o.centre[:2]) - camera[:2]) / np.linalg.norm(np.asarray(o.centre[:2]) - camera[:2])
        far = translator.config.far_side_std * (o.size[0] + o.size[1]) / 2
        assert cov[:2, :2] == pytest.approx(o.sigma_xy**2 * np.eye(2) + far**2 * np.outer(u, u))
        assert np.sqrt(cov[2, 2]) == pytest.approx(np.hypot(o.sigma_top, o.sigma_bottom) / 2)
    assert obs[scene.top].support == scene.base
    assert obs[scene.base].support == "table"


def test_objects_out_of_view_are_uninformative(stack):
    scene, _, _, belief, _ = stack
    assert scene.parked, "seed 3 should park at least one object"
    for name in scene.parked:
        assert name not in belief.estimates
        assert belief[Clear(name)] == 0.5
        for other in (scene.top, scene.far):
            for rel in (Relation.ON, Relation.LEFT_OF, Relation.CLOSE_TO, Relation.TOUCHING):
                assert belief.probs[rel][belief.index(name), belief.index(other)] == 0.5
                assert belief.probs[rel][belief.index(other), belief.index(name)] == 0.5


def test_depth_noise_widens_the_stds_and_softens_probabilities(stack):
    scene, frame, _, belief, _ = stack
    noisy = SensorNoise(depth_std=0.01).apply(frame, np.random.default_rng(0))
    translator = GeometricTranslator()
    soft = translator.translate(noisy)
    assert depth_noise_std(noisy.depth, noisy.segmentation, np.asarray(noisy.seg_ids)) == pytest.approx(0.01, rel=0.3)
    noisy_obs, clean_obs = translator.observe(noisy), GeometricTranslator().observe(frame)
    for name in (scene.top, scene.base, scene.far):
        assert noisy_obs[name].sigma_xy > clean_obs[name].sigma_xy
    atom = LeftOf(scene.base, scene.far)
    assert abs(soft[atom] - 0.5) <= abs(belief[atom] - 0.5)
    mean_u = [np.mean([u.mean() for u in b.atom_uncertainty().values()]) for b in (belief, soft)]
    assert mean_u[1] > mean_u[0]


def test_occluded_object_gets_a_larger_std(stack, primitive_env, stack_scene_builder):
    scene, frame, _, _, _ = stack
    in_the_open = GeometricTranslator().observe(frame)[scene.far]
    # the same object straight behind the stack, as seen from the scene camera at x = 0.4
    behind = stack_scene_builder(primitive_env, seed=3, far_xy=(-0.17, 0.10))
    assert behind.far == scene.far
    hidden = GeometricTranslator().observe(capture_frame(primitive_env))[scene.far]
    assert in_the_open.occluded < 0.05 and hidden.occluded > 0.1
    assert hidden.visibility < in_the_open.visibility
    assert hidden.sigma_xy > 1.5 * in_the_open.sigma_xy


@pytest.mark.ycb
def test_recovers_a_ycb_stack(ycb_rgbd_env, stack_scene_builder):
    scene = stack_scene_builder(ycb_rgbd_env, seed=5)
    frame = capture_frame(ycb_rgbd_env)
    belief = GeometricTranslator().translate(frame)
    assert On(scene.top, scene.base) in ycb_rgbd_env.unwrapped.symbolic_state()
    assert belief[On(scene.top, scene.base)] > 0.9
    assert belief[On(scene.far, scene.base)] < 0.1
    true = _true_centres(ycb_rgbd_env)
    for name in (scene.top, scene.base, scene.far):
        assert np.linalg.norm(np.asarray(belief.estimates[name].position) - true[name]) < 0.02


def test_frame_without_depth_anywhere_is_all_uninformative(stack):
    _, frame, _, _, _ = stack
    blank = dataclasses.replace(frame, depth=np.zeros_like(frame.depth))
    belief = GeometricTranslator().translate(blank)
    assert not belief.estimates
    assert np.all(belief.probs[Relation.CLEAR] == 0.5)
