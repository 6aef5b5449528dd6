"""SymbolicPerceptionWrapper: beliefs in observations, on-demand and wrist perception, fusion."""

from __future__ import annotations

import numpy as np
import pytest

from nesy_maniskill.perception import (
    BeliefSpace,
    SymbolicPerceptionWrapper,
    fuse_view,
    make_translator,
)
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState
from nesy_maniskill.symbolic.mrf import BPReport


def _mean_u(belief: ProbabilisticSymbolicState) -> float:
    return float(np.mean(np.concatenate([u.ravel() for u in belief.atom_uncertainty().values()])))


def test_wrapper_in_obs_mode_none(primitive_env):
    env = SymbolicPerceptionWrapper(primitive_env, seed=0)
    assert env.base_env is primitive_env.unwrapped
    assert isinstance(env.observation_space["symbolic"], BeliefSpace)
    obs, info = env.reset(seed=4)
    belief = obs["symbolic"]
    assert isinstance(belief, ProbabilisticSymbolicState)
    assert belief.objects == env.base_env.object_names
    assert env.observation_space["symbolic"].contains(belief)
    perception = info["perception"]
    assert perception["translator"] == "geometric" and perception["camera"] == "base_camera"
    assert perception["ms_translate"] > 0 and perception["ms_capture"] > 0
    assert isinstance(perception["mrf"], BPReport)
    assert perception["state"] == belief.threshold(0.5)
    assert set(belief.estimates) <= set(belief.objects) and belief.estimates

    obs, _, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert isinstance(obs["symbolic"], ProbabilisticSymbolicState)
    assert "perception" in info


def test_wrapper_noise_is_seeded_per_reset(primitive_env):
    env = SymbolicPerceptionWrapper(primitive_env, seed=1, refine_with_mrf=False)
    first, _ = env.reset(seed=6)
    again, _ = env.reset(seed=6)
    for rel, p in first["symbolic"].probs.items():
        # PhysX settles a reset scene to within a fraction of a millimetre of the last time (contact caches
        # depend on history), which is far below what sensor noise changes.
        np.testing.assert_allclose(p, again["symbolic"].probs[rel], rtol=0, atol=1e-3)
    other = SymbolicPerceptionWrapper(primitive_env, seed=2, refine_with_mrf=False)
    differs, _ = other.reset(seed=6)
    assert any(
        not np.allclose(p, differs["symbolic"].probs[rel], rtol=0, atol=1e-2)
        for rel, p in first["symbolic"].probs.items()
    )


@pytest.mark.ycb
def test_wrapper_in_obs_mode_rgb_depth_segmentation(ycb_rgbd_env):
    env = SymbolicPerceptionWrapper(ycb_rgbd_env, translator="oracle", seed=0)
    assert {"sensor_data", "symbolic"} <= set(env.observation_space.spaces)
    obs, info = env.reset(seed=2)
    assert "sensor_data" in obs and "base_camera" in obs["sensor_data"]
    # the oracle reads the simulator: its MRF-refined belief still reads as the truth
    assert info["perception"]["state"] == env.base_env.symbolic_state()
    assert obs["symbolic"].objects == env.base_env.object_names


def test_perceive_on_demand_and_stale_steps(primitive_env):
    env = SymbolicPerceptionWrapper(primitive_env, perceive_on_step=False, seed=0)
    obs, _ = env.reset(seed=4)
    first = obs["symbolic"]
    obs, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert obs["symbolic"] is first  # not perceived again
    fresh = env.perceive()
    assert fresh is env.belief and fresh is not first


def test_bad_arguments_are_refused(primitive_env):
    with pytest.raises(ValueError, match=r"unknown camera 'top'.*base_camera"):
        SymbolicPerceptionWrapper(primitive_env, camera="top")
    with pytest.raises(ValueError, match="unknown translator"):
        SymbolicPerceptionWrapper(primitive_env, translator="magic")
    with pytest.raises(ValueError, match="depth_dropout"):
        SymbolicPerceptionWrapper(primitive_env, depth_dropout=1.5)
    with pytest.raises(TypeError, match="calibrator"):
        SymbolicPerceptionWrapper(primitive_env, calibrator="temperature")


def test_fusing_two_independent_looks_lowers_uncertainty(primitive_env):
    tr = make_translator("noisy", confidence=1.5, logit_std=1.5, flip_prob=0.0, seed=3)
    env = SymbolicPerceptionWrapper(primitive_env, translator=tr, refine_with_mrf=False, seed=0)
    _, info = env.reset(seed=8)
    first = info["perception"]["evidence"]
    second = env.perceive()
    fused = fuse_view(first, second)
    assert _mean_u(fused) < min(_mean_u(first), _mean_u(second))


def test_wrist_look_is_fused_only_where_it_saw(primitive_env):
    env = SymbolicPerceptionWrapper(primitive_env, seed=0)
    env.reset(seed=4)
    before = env.belief
    view = env.perceive_wrist()
    assert env.percept.camera == "hand_camera" and env.percept.belief is view
    assert view.objects == before.objects
    fused = env.look_closer()
    assert fused is env.belief
    unseen = [n for n in before.objects if n not in view.estimates]
    for name in unseen:  # atoms among objects the wrist camera missed are unchanged
        for other in unseen:
            if other != name:
                k, j = before.index(name), before.index(other)
                for rel, p in before.probs.items():
                    if rel.arity == 2:
                        assert fused.probs[rel][k, j] == p[k, j]
