"""The simulator-reading translators: oracle = truth, noisy = truth through a stated model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from nesy_maniskill.perception import NoiseConfig, capture_frame, make_translator
from nesy_maniskill.symbolic.atoms import RELATIONS, Relation
from nesy_maniskill.symbolic.calibration import ece
from nesy_maniskill.symbolic.labels import atom_entries, truth_arrays


@pytest.fixture(scope="module")
def scene(primitive_env):
    primitive_env.reset(seed=11)
    frame = capture_frame(primitive_env, with_env=True)
    return frame, primitive_env.unwrapped.symbolic_state()


def _logits(belief, rel):
    p = np.clip(atom_entries(np.asarray(belief.probs[rel])), 1e-12, 1 - 1e-12)
    return np.log(p) - np.log1p(-p)


def test_oracle_equals_ground_truth(scene, primitive_env):
    frame, truth = scene
    oracle = make_translator("oracle")
    assert oracle.reads_simulator and "READS THE SIMULATOR" in type(oracle).__doc__
    belief = oracle.translate(frame)
    assert belief.threshold(0.5) == truth
    for atom, p in belief.items():
        assert p == (1.0 if atom in truth else 0.0)
    lo, hi = primitive_env.unwrapped.object_boxes()
    for k, name in enumerate(frame.object_names):
        est = belief.estimates[name]
        assert est.position == pytest.approx((lo[k] + hi[k]) / 2, abs=1e-5)
        assert est.size == pytest.approx(primitive_env.unwrapped.object_specs[name].size)
        assert 0.0 <= est.visibility <= 1.0
        assert not np.any(est.covariance_matrix)  # the truth is exact: a zero covariance


def test_simulator_readers_refuse_frames_without_the_env(scene):
    frame, _ = scene
    blind = dataclasses.replace(frame, env=None)
    for name in ("oracle", "noisy"):
        with pytest.raises(ValueError, match="reads the simulator"):
            make_translator(name).translate(blind)


def test_noisy_without_noise_is_the_oracle(scene):
    frame, _ = scene
    oracle = make_translator("oracle").translate(frame)
    none = NoiseConfig.none()
    noisy = make_translator(
        "noisy", **{f.name: getattr(none, f.name) for f in dataclasses.fields(none)}
    ).translate(frame)
    for rel in RELATIONS:
        np.testing.assert_array_equal(noisy.probs[rel], oracle.probs[rel])
    assert noisy.estimates == oracle.estimates


def test_finite_confidence_without_noise_is_sigmoid_of_confidence(scene):
    frame, truth = scene
    belief = make_translator(
        "noisy", confidence=3.0, logit_std=0.0, flip_prob=0.0, occlusion=0.0, position_std=0.0
    ).translate(frame)
    t = truth_arrays(truth)
    for rel in RELATIONS:
        want = np.where(t[rel], 1 / (1 + math.exp(-3.0)), 1 / (1 + math.exp(3.0)))
        np.testing.assert_allclose(atom_entries(belief.probs[rel]), atom_entries(want))


def test_sensor_noise_has_the_configured_spread(scene):
    frame, truth = scene
    t = truth_arrays(truth)
    tr = make_translator(
        "noisy", confidence=3.0, logit_std=1.5, flip_prob=0.0, occlusion=0.0, seed=0
    )
    residuals = []
    for _ in range(20):
        belief = tr.translate(frame)
        for rel in (Relation.ON, Relation.LEFT_OF, Relation.CLEAR):  # asymmetric: no mirroring
            sign = np.where(atom_entries(t[rel]), 1.0, -1.0)
            residuals.append(_logits(belief, rel) - 3.0 * sign)
    r = np.concatenate(residuals)
    assert abs(r.mean()) < 0.1
    assert r.std() == pytest.approx(1.5, rel=0.08)
    sym = tr.translate(frame).probs[Relation.CLOSE_TO]
    np.testing.assert_array_equal(sym, sym.T)


def test_bias_flips_are_systematic_and_at_the_configured_rate(scene):
    frame, truth = scene
    t = truth_arrays(truth)
    tr = make_translator("noisy", logit_std=1.0, flip_prob={"LeftOf": 0.3}, occlusion=0.0, seed=1)
    looks = [tr.translate(frame) for _ in range(2)]
    wrong = [
        (atom_entries(b.probs[Relation.LEFT_OF]) > 0.5) != atom_entries(t[Relation.LEFT_OF])
        for b in looks
    ]
    # the same atoms are flipped in both looks (sensor noise of std 1 cannot undo a flip
    # of confidence 3 often), and only LeftOf is affected
    assert np.mean(wrong[0] == wrong[1]) > 0.95
    assert 0.15 < wrong[0].mean() < 0.45
    on_wrong = (atom_entries(looks[0].probs[Relation.ON]) > 0.5) != atom_entries(t[Relation.ON])
    assert on_wrong.mean() < 0.05


def test_occlusion_moves_hidden_objects_toward_one_half(primitive_env):
    primitive_env.reset(seed=11)
    frame = capture_frame(primitive_env, with_env=True)
    # hide one object from the translator's view (the segmentation no longer shows it)
    name = frame.object_names[0]
    sid = frame.seg_ids[0]
    seg = np.where(frame.segmentation == sid, -1, frame.segmentation)
    hidden = dataclasses.replace(frame, segmentation=seg)
    tr = make_translator("noisy", logit_std=0.0, flip_prob=0.0, occlusion=1.0)
    belief = tr.translate(hidden)
    assert belief.estimates[name].visibility == 0.0
    k = belief.index(name)
    assert belief.probs[Relation.CLEAR][k] == 0.5
    assert np.all(np.delete(belief.probs[Relation.ON][k], k) == 0.5)
    # everything else keeps confident evidence scaled by its own visibility
    others = [n for n in frame.object_names if n != name]
    vis = {n: belief.estimates[n].visibility for n in others}
    assert max(vis.values()) > 0.5
    for n in others:
        p = belief.probs[Relation.CLEAR][belief.index(n)]
        assert abs(p - 0.5) == pytest.approx(1 / (1 + math.exp(-3.0 * vis[n])) - 0.5)


def test_noisy_positions_carry_the_configured_noise(scene):
    frame, _ = scene
    exact = make_translator("oracle").translate(frame).estimates
    tr = make_translator("noisy", position_std=0.01, seed=2)
    errs = np.concatenate(
        [
            np.asarray(est.position) - np.asarray(exact[n].position)
            for _ in range(20)
            for n, est in tr.translate(frame).estimates.items()
        ]
    )
    assert errs.std() == pytest.approx(0.01, rel=0.15)
    est = next(iter(tr.translate(frame).estimates.values()))
    np.testing.assert_allclose(est.covariance_matrix, np.diag([1e-4, 1e-4, 1e-4, 0.0]))  # its stated noise


def test_noise_with_matched_spread_is_calibrated_on_a_balanced_relation(scene):
    # logit_std**2 == 2 * confidence makes the logit the evidence's log-odds; LeftOf holds
    # for about half the ordered pairs of a scene, so its probabilities come out calibrated
    frame, truth = scene
    t = atom_entries(truth_arrays(truth)[Relation.LEFT_OF])
    assert 0.35 < t.mean() < 0.65
    tr = make_translator(
        "noisy", confidence=2.0, logit_std=2.0, flip_prob=0.0, occlusion=0.0, seed=4
    )
    p = np.concatenate(
        [atom_entries(tr.translate(frame).probs[Relation.LEFT_OF]) for _ in range(60)]
    )
    y = np.tile(t, 60)
    assert ece(p, y) < 0.05
    # far more noise than the confidence accounts for: p = sigmoid(z) overstates it
    overconfident = make_translator(
        "noisy", confidence=1.0, logit_std=3.0, flip_prob=0.0, occlusion=0.0, seed=4
    )
    q = np.concatenate(
        [atom_entries(overconfident.translate(frame).probs[Relation.LEFT_OF]) for _ in range(60)]
    )
    assert ece(q, y) > 0.1 > 2 * ece(p, y)


def test_noisy_perceptions_depend_on_the_episode_seed_alone(primitive_env):
    """The wrapper reseeds the translator on every seeded reset, so an episode perceives the
    same noise whichever episodes the worker ran before it."""
    from nesy_maniskill.perception import SymbolicPerceptionWrapper

    wrapper = SymbolicPerceptionWrapper(primitive_env, translator="noisy")

    def first_two(seed):
        obs, _ = wrapper.reset(seed=seed)
        return [np.asarray(b.probs[Relation.ON]) for b in (obs["symbolic"], wrapper.perceive())]

    a = first_two(5)
    first_two(6)
    b = first_two(5)
    # equal up to PhysX's history effects on the settled poses (~1e-6 here); the noise is ~0.1
    assert all(np.allclose(x, y, atol=1e-4) for x, y in zip(a, b, strict=True))
    assert np.abs(a[0] - a[1]).max() > 1e-2  # fresh noise per perception within the episode  # fresh noise per perception within the episode
