"""The simulated sensors: each noise effect against its formula on synthetic depth, the
``noisy`` sensor and domain randomization in the env (seeded, true calibration)."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import nesy_maniskill  # noqa: F401
from nesy_maniskill.tasks import sensors
from nesy_maniskill.tasks.capture import SCENE_CAMERA, WRIST_CAMERA
from nesy_maniskill.tasks.sensors import (
    DEFAULT_SENSOR,
    SensorModel,
    available_sensors,
    register_sensor,
    sensor_model,
)
from nesy_maniskill.tasks.sensors import depth_noise as dn
from nesy_maniskill.tasks.sensors import rgb_noise as rn
from nesy_maniskill.tasks.sensors.randomization import (
    DomainRandomizationConfig,
    jitter_pose,
    sample_lighting,
)

K = np.array([[186.0, 0.0, 112.0], [0.0, 186.0, 112.0], [0.0, 0.0, 1.0]])
CFG = dn.DepthNoiseConfig()


def _rng(seed=0):
    return np.random.default_rng(seed)


def _plane(z, shape=(224, 224)):
    return np.full(shape, z, np.float32)


# ------------------------------------------------------------------ depth effects
@pytest.mark.parametrize("z", [0.3, 0.7, 1.5, 2.5])
def test_axial_noise_std_follows_nguyen_2012(z):
    noisy = dn.add_axial_noise(_plane(z, (256, 256)), _rng(), CFG)
    expected = 0.0012 + 0.0019 * (z - 0.4) ** 2
    assert float(dn.axial_sigma(z, CFG)) == pytest.approx(expected)
    assert np.std(noisy - z) == pytest.approx(expected, rel=0.03)
    assert abs(np.mean(noisy - z)) < 0.05 * expected
    assert np.all(dn.add_axial_noise(_plane(0.0, (8, 8)), _rng(), CFG) == 0.0)  # holes stay holes


def test_disparity_quantisation_levels_are_spaced_as_the_formula_says():
    f = 186.0
    depth = np.linspace(0.5, 1.5, 224 * 224, dtype=np.float32).reshape(224, 224)
    out = dn.quantise_disparity(depth, f, CFG)
    disparity = f * CFG.baseline / out.astype(np.float64)
    steps = disparity / CFG.disparity_step_px
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)  # every value on a 1/8 px level
    levels = np.unique(np.round(steps))
    assert np.all(np.diff(levels) == 1)  # consecutive levels
    # level spacing in depth: dz = z^2 / (f B) * step, e.g. 1.8 mm at 0.5 m, 15 mm at 1.5 m
    z = np.sort(np.unique(out))
    gaps = np.diff(z)
    expected = z[:-1] ** 2 / (f * CFG.baseline) * CFG.disparity_step_px
    np.testing.assert_allclose(gaps, expected, rtol=0.02)
    assert np.max(np.abs(out - depth)) <= 0.5 * 1.5**2 / (f * CFG.baseline) * CFG.disparity_step_px * 1.02


def test_lateral_shift_is_subpixel_gaussian():
    np.testing.assert_allclose(dn.lateral_shift(_plane(0.8), _rng(), CFG), 0.8, atol=1e-6)  # a flat plane stays flat
    slope = 0.001  # m per column: the shift along u shows as slope * du
    depth = (0.5 + slope * np.arange(224, dtype=np.float32))[None, :].repeat(224, axis=0)
    out = dn.lateral_shift(depth, _rng(), CFG)
    du = (out - depth)[:, 2:-2] / slope  # away from the replicated border
    assert np.std(du) == pytest.approx(CFG.lateral_sigma_px, rel=0.03)
    holes = depth.copy()
    holes[100, 100] = 0.0
    shifted = dn.lateral_shift(holes, _rng(), CFG)
    assert shifted[100, 100] == 0.0  # never averaged with "no depth"


def test_holes_at_a_step_edge_and_not_on_a_flat_plane():
    assert not dn.discontinuity_holes(_plane(0.7), CFG).any()
    step = _plane(0.7)
    step[:, 112:] = 0.6  # a 10 cm step at column 112
    holes = dn.discontinuity_holes(step, CFG)
    assert holes[:, 111:113].all() and holes.sum() == 2 * 224
    small = _plane(0.7)
    small[:, 112:] = 0.7 - 0.5 * CFG.jump_threshold
    assert not dn.discontinuity_holes(small, CFG).any()


def test_dark_surfaces_drop():
    rgb = np.full((64, 64, 3), 120, np.uint8)
    rgb[10:20, 10:20] = 5
    holes = dn.dark_holes(rgb, CFG)
    assert holes[10:20, 10:20].all() and holes.sum() == 100


def _tilted_plane(tilt_deg, z0=0.7, size=64, f=4000.0):
    """Depth of a plane through (0, 0, z0) tilted about the camera's x axis, seen through a
    near-orthographic camera (large f) so every ray meets it at about ``tilt_deg``."""
    intr = np.array([[f, 0.0, size / 2], [0.0, f, size / 2], [0.0, 0.0, 1.0]])
    v, u = np.mgrid[0:size, 0:size]
    ry = (v - size / 2) / f
    t = np.deg2rad(tilt_deg)
    normal_y, normal_z = np.sin(t), np.cos(t)
    depth = (normal_z * z0) / (normal_y * ry + normal_z)  # n . (r z) = n . p0 with r = (rx, ry, 1)
    return depth.astype(np.float32), intr


def test_incidence_angle_and_grazing_dropout():
    for tilt in (0.0, 45.0, 80.0):
        depth, intr = _tilted_plane(tilt)
        angle = np.degrees(dn.incidence_angle(depth, intr))
        assert np.median(angle) == pytest.approx(tilt, abs=0.5)
    depth, intr = _tilted_plane(0.0)
    assert not dn.grazing_holes(depth, intr, _rng(), CFG).any()
    depth, intr = _tilted_plane(80.0, size=256)
    dropped = dn.grazing_holes(depth, intr, _rng(), CFG).mean()
    assert dropped == pytest.approx((80.0 - 70.0) / (85.0 - 70.0), abs=0.02)


def test_noisy_depth_on_a_flat_plane_is_dense_and_within_its_error():
    z = 0.7
    rgb = np.full((224, 224, 3), 150, np.uint8)
    out = dn.noisy_depth(_plane(z), rgb, K, _rng(), CFG)
    valid = out > 0
    assert valid.mean() > 0.99
    sigma = float(dn.axial_sigma(z, CFG))
    step = z**2 / (K[0, 0] * CFG.baseline) * CFG.disparity_step_px
    assert np.sqrt(np.mean((out[valid] - z) ** 2)) < np.sqrt(sigma**2 + (step / 2) ** 2)  # noise + rounding
    assert abs(np.mean(out[valid]) - z) < step / 2
    far = dn.noisy_depth(_plane(CFG.max_range + 0.5), rgb, K, _rng(), CFG)
    assert not far.any()  # beyond the sensor's range


# ------------------------------------------------------------------ colour
def test_rgb_noise_std_and_exposure():
    cfg = rn.RGBNoiseConfig(exposure_log_sigma=0.0)
    flat = np.full((256, 256, 3), 100, np.uint8)
    out = rn.noisy_rgb(flat, _rng(), cfg).astype(np.float64)
    expected = float(rn.pixel_sigma(np.float32(100.0), cfg))
    assert expected == pytest.approx(np.sqrt(2.0**2 + 0.04 * 100))
    assert np.std(out) == pytest.approx(np.sqrt(expected**2 + 1 / 12), rel=0.03)  # + rounding
    gains = [rn.exposure_gain(_rng(s), rn.RGBNoiseConfig()) for s in range(2000)]
    assert np.std(np.log(gains)) == pytest.approx(0.1, rel=0.05)
    bright = rn.noisy_rgb(np.full((8, 8, 3), 250, np.uint8), _rng(), rn.RGBNoiseConfig(exposure_log_sigma=1.0))
    assert bright.dtype == np.uint8


# ------------------------------------------------------------------ randomization helpers
def test_jitter_and_lighting_are_seeded_and_within_their_ranges():
    import sapien

    cfg = DomainRandomizationConfig()
    pose = sapien.Pose(p=[0.4, 0.0, 0.55])
    a, b = jitter_pose(pose, _rng(1), cfg), jitter_pose(pose, _rng(1), cfg)
    assert np.array_equal(a.p, b.p) and np.array_equal(a.q, b.q)
    offsets = np.array([jitter_pose(pose, _rng(s), cfg).p - pose.p for s in range(500)])
    assert np.std(offsets) == pytest.approx(cfg.camera_position_sigma, rel=0.1)
    light = sample_lighting(_rng(2), cfg)
    assert cfg.ambient[0] <= light.ambient <= cfg.ambient[1]
    assert np.linalg.norm(light.key_direction) == pytest.approx(1.0) and light.key_direction[2] < 0


# ------------------------------------------------------------------ in the env
@pytest.fixture(scope="module")
def noisy_env():
    env = gym.make("NeSySimpleStack-v1", object_set="primitive", num_objects=3, obs_mode="none",
                   sensor="noisy", domain_randomization=True)
    yield env.unwrapped
    env.close()


@pytest.fixture(scope="module")
def ideal_env():
    env = gym.make("NeSySimpleStack-v1", object_set="primitive", num_objects=3, obs_mode="rgb+depth")
    yield env.unwrapped
    env.close()


def test_bad_sensor_options_fail_naming_the_choices():
    with pytest.raises(ValueError, match=r"unknown sensor 'kinect'; valid choices: \['ideal', 'noisy', 'stereo'\]"):
        gym.make("NeSySimpleStack-v1", sensor="kinect")
    with pytest.raises(ValueError, match="domain_randomization must be True or False"):
        gym.make("NeSySimpleStack-v1", domain_randomization="yes")


def test_same_seed_and_captures_give_the_same_images(noisy_env):
    def episode(seed):
        noisy_env.reset(seed=seed)
        first = noisy_env.capture([SCENE_CAMERA, WRIST_CAMERA])
        second = noisy_env.capture([SCENE_CAMERA])[SCENE_CAMERA]
        return first, second

    a, a2 = episode(5)
    episode(6)  # whatever ran in between
    b, b2 = episode(5)
    for cam in (SCENE_CAMERA, WRIST_CAMERA):
        assert np.array_equal(a[cam].rgb, b[cam].rgb) and np.array_equal(a[cam].depth, b[cam].depth)
    assert np.array_equal(a2.depth, b2.depth)
    assert not np.array_equal(a[SCENE_CAMERA].depth, a2.depth)  # a new view, new noise
    assert not np.array_equal(a[SCENE_CAMERA].rgb, a2.rgb)


def test_noisy_depth_is_noisy_and_mostly_valid(noisy_env, ideal_env):
    noisy_env.reset(seed=7)
    ideal_env.reset(seed=7)
    for cam in (SCENE_CAMERA, WRIST_CAMERA):
        noisy = noisy_env.capture([cam])[cam]
        valid = noisy.depth > 0
        assert 0.6 < valid.mean() < 0.995, cam
        assert noisy.rgb.dtype == np.uint8 and noisy.depth.dtype == np.float32
    ideal = ideal_env.capture([SCENE_CAMERA])[SCENE_CAMERA]
    assert (ideal.depth > 0).mean() > 0.9


def test_ideal_capture_is_the_render(ideal_env):
    obs, _ = ideal_env.reset(seed=3)
    cap = ideal_env.capture([SCENE_CAMERA])[SCENE_CAMERA]
    assert np.array_equal(cap.rgb, obs["sensor_data"][SCENE_CAMERA]["rgb"][0].numpy())
    assert np.array_equal(cap.depth, obs["sensor_data"][SCENE_CAMERA]["depth"][0, ..., 0].numpy().astype(np.float32) / 1000.0)


def test_without_randomization_the_scene_camera_is_where_it_always_was(ideal_env):
    for seed in (0, 1):
        ideal_env.reset(seed=seed)
        c2w = ideal_env.capture([SCENE_CAMERA])[SCENE_CAMERA].cam2world
        eye, target = np.array([0.40, 0.0, 0.55]), np.array([-0.06, 0.0, 0.0])
        np.testing.assert_allclose(c2w[:3, 3], eye, atol=1e-6)
        np.testing.assert_allclose(c2w[:3, 2], (target - eye) / np.linalg.norm(target - eye), atol=1e-6)
        np.testing.assert_allclose(c2w[2, 0], 0.0, atol=1e-6)  # no roll: image x stays horizontal
    np.testing.assert_allclose(ideal_env.scene.sub_scenes[0].render_system.ambient_light, [0.3] * 3)  # ManiSkill's


def _table_height(capture, table_id):
    """Median world z of the table's pixels back-projected through the capture's calibration."""
    v, u = np.nonzero((capture.segmentation == table_id) & (capture.depth > 0))
    z = capture.depth[v, u]
    k = capture.intrinsics
    cam = np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z, np.ones_like(z)])
    return float(np.median((capture.cam2world @ cam)[2]))


def test_randomization_varies_per_seed_and_keeps_the_true_calibration(noisy_env):
    table_id = int(noisy_env.table_scene.table.per_scene_id[0])

    def episode(seed):
        noisy_env.reset(seed=seed)
        cap = noisy_env.capture([SCENE_CAMERA])[SCENE_CAMERA]
        ambient = np.array(noisy_env.scene.sub_scenes[0].render_system.ambient_light)
        return cap, ambient

    a, amb_a = episode(11)
    b, amb_b = episode(12)
    a2, amb_a2 = episode(11)
    assert np.array_equal(a.cam2world, a2.cam2world) and np.array_equal(amb_a, amb_a2)
    assert not np.allclose(a.cam2world, b.cam2world) and not np.allclose(amb_a, amb_b)
    for cap in (a, b):
        assert 0.0 < np.linalg.norm(cap.cam2world[:3, 3] - [0.40, 0.0, 0.55]) < 0.15
        assert abs(_table_height(cap, table_id)) < 0.004  # the table top is at z = 0


# ------------------------------------------------------------------ the registry
def test_sensor_models_are_registered_by_name_and_say_whether_their_images_are_exact():
    assert available_sensors() == ["ideal", "noisy", "stereo"] and DEFAULT_SENSOR == "ideal"
    exact = {name: sensor_model(name).exact for name in available_sensors()}
    assert exact == {"ideal": True, "noisy": False, "stereo": False}  # only exact renders get perception's noise
    assert all(sensor_model(name).name == name and sensor_model(name).description for name in available_sensors())
    with pytest.raises(ValueError, match=r"unknown sensor 'kinect'; valid choices: \['ideal', 'noisy', 'stereo'\]"):
        sensor_model("kinect")


def test_a_registered_sensor_model_serves_the_env_by_its_name(monkeypatch):
    available_sensors()  # the built-ins registered, then a copy of the registry for this test
    monkeypatch.setattr(sensors._REGISTRY, "_entries", dict(sensors._REGISTRY._entries))

    @register_sensor("test-dark", description="every colour pixel black")
    class Dark(SensorModel):
        def sense(self, env, capture, rng):
            return dataclasses.replace(capture, rgb=np.zeros_like(capture.rgb))

    env = gym.make("NeSySimpleStack-v1", object_set="primitive", num_objects=3, obs_mode="none", sensor="test-dark")
    try:
        env.reset(seed=0)
        capture = env.unwrapped.capture()[SCENE_CAMERA]
        assert capture.sensor is sensor_model("test-dark") and not capture.sensor.exact
        assert not capture.rgb.any() and capture.depth.any()
    finally:
        env.close()


def test_every_capture_names_the_model_that_delivered_it(noisy_env, ideal_env):
    for env in (noisy_env, ideal_env):
        env.reset(seed=0)
        assert env.capture()[SCENE_CAMERA].sensor is env.sensor
    assert (noisy_env.sensor.name, ideal_env.sensor.name) == ("noisy", "ideal")
