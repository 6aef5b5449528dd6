"""The ``stereo`` sensor: the matcher on a synthetic pair, the IR geometry, and in the env
depth of the table top (a plane at a known place) within the matcher's expected error."""

import cv2
import gymnasium as gym
import numpy as np
import pytest

import nesy_maniskill  # noqa: F401
from nesy_maniskill.tasks.capture import SCENE_CAMERA, WRIST_CAMERA
from nesy_maniskill.tasks.sensors.stereo import IRGeometry, StereoConfig, sgbm_depth

K = np.array([[186.0, 0.0, 112.0], [0.0, 186.0, 112.0], [0.0, 0.0, 1.0]])
CFG = StereoConfig()


def test_ir_pixels_line_up_with_the_colour_pixels():
    geo = IRGeometry.of(K, 224, 224, CFG)
    assert geo.pad % 16 == 0 and geo.pad * 1.0 >= K[0, 0] * CFG.ir_scale * CFG.baseline / CFG.min_depth
    assert (geo.width, geo.height) == (round(224 * CFG.ir_scale) + geo.pad, round(224 * CFG.ir_scale))
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.3, 0.3, 50), rng.uniform(-0.3, 0.3, 50), rng.uniform(0.5, 1.0, 50)])
    colour = (K @ points.T).T
    ir = (geo.intrinsics @ points.T).T
    u_colour, u_ir = colour[:, 0] / colour[:, 2], ir[:, 0] / ir[:, 2]
    v_colour, v_ir = colour[:, 1] / colour[:, 2], ir[:, 1] / ir[:, 2]
    s = CFG.ir_scale  # pixel centres: (u + 0.5) * s - 0.5, shifted right by the pad
    np.testing.assert_allclose(u_ir, (u_colour + 0.5) * s - 0.5 + geo.pad, atol=1e-9)
    np.testing.assert_allclose(v_ir, (v_colour + 0.5) * s - 0.5, atol=1e-9)
    ir_image = np.arange(geo.width * geo.height, dtype=np.float64).reshape(geo.height, geo.width)
    sampled = geo.to_colour_grid(ir_image)
    assert sampled.shape == (224, 224)
    assert sampled[0, 0] == ir_image[round(0.5 * s - 0.5), geo.pad + round(0.5 * s - 0.5)]


@pytest.mark.parametrize("z", [0.45, 0.6, 0.9])
def test_sgbm_recovers_a_fronto_parallel_plane(z):
    """A random-dot pair shifted by the disparity of a plane at ``z`` gives ``z`` back."""
    geo = IRGeometry.of(K, 224, 224, CFG)
    disparity = geo.intrinsics[0, 0] * CFG.baseline / z  # ~23 px, fractional
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur((rng.random((geo.height, geo.width + 64)) < 0.2).astype(np.float32) * 255, (0, 0), 0.8)
    left = np.clip(texture[:, : geo.width], 0, 255).astype(np.uint8)
    xs = np.arange(geo.width, dtype=np.float32)[None, :].repeat(geo.height, 0)
    ys = np.arange(geo.height, dtype=np.float32)[:, None].repeat(geo.width, 1)
    right = cv2.remap(texture, xs + np.float32(disparity), ys, cv2.INTER_LINEAR)  # right(u) = left(u + d)
    right = np.clip(right, 0, 255).astype(np.uint8)
    depth = sgbm_depth(left, right, geo, CFG)
    valid = depth > 0
    assert valid.mean() > 0.95
    found = geo.intrinsics[0, 0] * CFG.baseline / depth[valid]
    # px: SGBM's sub-pixel accuracy; it pulls towards whole pixels, worst at half-pixel disparities
    assert np.median(np.abs(found - disparity)) < 0.3
    assert np.percentile(np.abs(found - disparity), 90) < 0.5
    assert abs(np.median(depth[valid]) - z) < z * 0.3 / disparity  # z = f B / d, to that accuracy


@pytest.fixture(scope="module")
def stereo_env():
    env = gym.make("NeSySimpleStack-v1", object_set="primitive", num_objects=3, obs_mode="rgb", sensor="stereo")
    yield env.unwrapped
    env.close()


def _plane_depth(capture):
    """True z-depth of every pixel's ray where it meets the table top (world z = 0)."""
    h, w = capture.depth.shape
    k, c2w = capture.intrinsics, capture.cam2world
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones((h, w))], axis=-1)  # z = 1
    world_rays = rays @ c2w[:3, :3].T
    return -c2w[2, 3] / world_rays[..., 2]  # the ray's camera-z at the plane (its z component is 1)


@pytest.mark.parametrize("camera", [SCENE_CAMERA, WRIST_CAMERA])
def test_table_top_depth_is_within_the_matchers_error(stereo_env, camera):
    stereo_env.reset(seed=2)
    cap = stereo_env.capture([camera])[camera]
    table = cap.segmentation == int(stereo_env.table_scene.table.per_scene_id[0])
    valid = table & (cap.depth > 0)
    assert valid.sum() / table.sum() > 0.85
    truth = _plane_depth(cap)[valid]
    geo = stereo_env._stereo.rigs[camera].geometry
    px_error = np.abs(cap.depth[valid] - truth) * geo.intrinsics[0, 0] * CFG.baseline / truth**2  # in disparity px
    assert np.median(px_error) < 0.3  # SGBM's sub-pixel accuracy, 0.1-0.3 px (slanted planes worse)
    assert np.median(np.abs(cap.depth[valid] - truth) / truth) < 0.015  # a D435's spec: < 2 % at 2 m


def test_stereo_is_seeded_registered_and_keeps_the_pattern_out_of_colour(stereo_env):
    stereo_env.reset(seed=4)
    a = stereo_env.capture([SCENE_CAMERA])[SCENE_CAMERA]
    stereo_env.reset(seed=4)
    b = stereo_env.capture([SCENE_CAMERA])[SCENE_CAMERA]
    assert np.array_equal(a.depth, b.depth) and np.array_equal(a.rgb, b.rgb)
    assert not any("_ir_" in uid for uid in stereo_env.scene.sensors)  # not cameras users name
    obs = stereo_env.get_obs()
    assert set(obs["sensor_data"]) == {SCENE_CAMERA, WRIST_CAMERA}
    # the projector is dark for the colour camera: its render equals one of a scene without it
    ideal = gym.make("NeSySimpleStack-v1", object_set="primitive", num_objects=3, obs_mode="rgb")
    ideal_obs, _ = ideal.reset(seed=4)
    assert np.array_equal(obs["sensor_data"][SCENE_CAMERA]["rgb"], ideal_obs["sensor_data"][SCENE_CAMERA]["rgb"])
    ideal.close()
