"""The model fit wired into ``rgbd``: on synthetic noisy depth of three catalogue objects
(ray-cast as in :mod:`test_pose_fit`), the fitted estimates sit where the objects are,
carry the catalogue's size and a covariance whose 95 % region holds the truth, and beat
the boxes drawn around the visible points. Identities are given (the identity classifier
knows the YCB looks, not these flat colours): the test is of the geometry."""

from __future__ import annotations

import numpy as np
import pytest
from test_pose_fit import EYE, SPECS, K, look_at, on_table, render

from nesy_maniskill.perception.rgbd.pose_fit import PoseFitConfig
from nesy_maniskill.perception.rgbd.translator import RGBDConfig, RGBDTranslator, observe
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.sensors.depth_noise import DepthNoiseConfig, noisy_depth

OBJECTS = [on_table("008_pudding_box", 0.02, 0.03, 0.7), on_table("005_tomato_soup_can", -0.1, -0.08),
           on_table("003_cracker_box", 0.12, -0.1, 0.3)]
CONFIDENCE = 0.95


@pytest.fixture(scope="module")
def frame():
    cam = look_at(EYE, (0.0, 0.0, 0.03))
    depth, owner = render(OBJECTS, cam)
    rgb = np.full((*owner.shape, 3), 120, np.uint8)
    for k, colour in enumerate([(200, 200, 60), (180, 40, 40), (40, 40, 180)]):
        rgb[owner == k + 1] = colour
    depth = noisy_depth(depth, rgb, K, np.random.default_rng(0), DepthNoiseConfig())
    return SensorFrame(
        rgb=rgb, depth=depth, intrinsics=K, cam2world=cam, object_names=("o0", "o1", "o2"),
        catalogue=tuple(SPECS[o[0]] for o in OBJECTS), robot=RobotBody(np.zeros(9), np.array([[3.0, 3.0, 3.0]]), 0.008),
    )


class _Told(RGBDTranslator):
    """``rgbd`` told each segment's identity (the object whose centre is nearest), at CONFIDENCE."""

    def _identify(self, frame):
        obs = observe(frame, self.config)
        q = np.zeros((len(obs.segments), len(OBJECTS)))
        for s, m in enumerate(obs.segments):
            q[s, np.argmin([np.linalg.norm(m.centre_xy - o[1][:2]) for o in OBJECTS])] = CONFIDENCE
        return obs, q


def _estimates(frame, fit: bool):
    tr = _Told(RGBDConfig(fit=fit, pose_fit=PoseFitConfig(shape_source="primitive")))
    return tr.translate(frame).estimates


def test_fitted_estimates_are_where_the_objects_are_with_the_catalogue_size(frame):
    fitted, boxes = _estimates(frame, True), _estimates(frame, False)
    assert set(fitted) == {"o0", "o1", "o2"}
    err_fit, err_box = [], []
    for k, (model, centre, _) in enumerate(OBJECTS):
        est = fitted[f"o{k}"]
        err_fit.append(np.linalg.norm(np.asarray(est.position) - centre))
        err_box.append(np.linalg.norm(np.asarray(boxes[f"o{k}"].position) - centre))
        # the catalogue's size, weighted by the identity's confidence
        assert np.max(np.abs(np.asarray(est.size) - SPECS[model].size)) < 0.05 * 0.05 + 1e-3
        assert est.within_95(centre) and est.covariance_matrix.shape == (4, 4)
    assert max(err_fit) < 0.006 and np.median(err_fit) < np.median(err_box)


def test_without_the_fit_the_boxes_keep_their_box_stds(frame):
    """Isotropic across the view, wider along it (the far side unseen), nothing tying
    the height or the yaw to the footprint."""
    camera = frame.cam2world[:3, 3]
    for est in _estimates(frame, False).values():
        cov = est.covariance_matrix
        u = np.subtract(est.position[:2], camera[:2])
        u /= np.linalg.norm(u)
        across = np.array([-u[1], u[0]])
        assert across @ cov[:2, :2] @ u == pytest.approx(0.0, abs=1e-12)
        assert u @ cov[:2, :2] @ u > across @ cov[:2, :2] @ across > 0
        assert not np.any(cov[2:, :2]) and cov[2, 3] == 0.0


def test_an_unidentified_segment_keeps_its_measured_box(frame):
    """No identity above ``fit_min_weight``: nothing is fitted, the box is what the points say."""
    tr = _Told(RGBDConfig(fit=True, fit_min_weight=0.99, pose_fit=PoseFitConfig(shape_source="primitive")))
    plain = _estimates(frame, False)
    for name, est in tr.translate(frame).estimates.items():
        assert est == plain[name]


def test_a_close_view_dominates_a_far_one_when_fused():
    """The same box fitted from 70 cm and from 25 cm (noisy depth; the close view sees
    two of its sides: one face seen from above would pin only the height): fused by
    precision, the estimate follows the close view, and is no less sure than it."""
    from test_pose_fit import fit_scene

    from nesy_maniskill.symbolic.atoms import ObjectEstimate
    from nesy_maniskill.symbolic.fusion import fuse_estimates

    truth = on_table("008_pudding_box", 0.0, 0.0, 0.4)
    rng = np.random.default_rng(5)
    looks = {}
    for name, eye in (("far", (0.1, -0.45, 0.55)), ("near", (-0.1, -0.15, 0.2))):
        fit = fit_scene([truth], eye, rng, target=(0.0, 0.0, 0.02))
        looks[name] = ObjectEstimate("o", fit.position, fit.size, fit.yaw, 1.0, fit.covariance)
    far, near = looks["far"], looks["near"]
    assert np.trace(near.covariance_matrix[:3, :3]) < np.trace(far.covariance_matrix[:3, :3])
    fused = fuse_estimates(far, near)
    to_near = np.linalg.norm(np.subtract(fused.position, near.position))
    assert to_near < 0.5 * np.linalg.norm(np.subtract(far.position, near.position)) + 1e-4
    assert np.trace(fused.covariance_matrix[:3, :3]) <= np.trace(near.covariance_matrix[:3, :3])


@pytest.mark.slow
@pytest.mark.ycb
def test_the_fit_keeps_a_three_high_tower_standing_in_the_belief():
    """The smoke protocol's Simple Stack, seed 1, after the oracle built its tower (a soup can
    on a Rubik's cube on a sugar box): the fitted belief must say what the boxes say."""
    from nesy_maniskill.eval.episode import EpisodeRequest
    from nesy_maniskill.eval.protocol import Protocol
    from nesy_maniskill.eval.runner import run_episode
    from nesy_maniskill.perception import Perceiver, make_translator
    from nesy_maniskill.symbolic.atoms import Relation

    job = next(j for j in Protocol.load("eval/smoke.yaml").jobs() if j.spec.policy == "oracle" and j.spec.seed == 1)
    cache: dict = {}
    assert run_episode(EpisodeRequest(job.spec), cache).success
    env = cache["env"].unwrapped
    truth = {str(a) for a in env.symbolic_state()}
    try:
        for fit in (False, True):
            perceiver = Perceiver(cache["env"], make_translator("rgbd", fit=fit))
            perceiver.reseed(1)
            belief = perceiver.perceive().evidence
            on = belief.probs[Relation.ON]
            names = belief.objects
            for a in ("On(o1, o2)", "On(o2, o0)"):
                assert a in truth
                top, below = a[3:-1].split(", ")
                assert on[names.index(top), names.index(below)] > 0.5, (fit, a)
    finally:
        cache["env"].close()
