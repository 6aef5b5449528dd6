"""Frames, the registry, settings checks, sensor noise and the geometry helpers (no env)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from nesy_maniskill.perception import (
    GeometricTranslator,
    NoiseConfig,
    PerceptionFrame,
    SensorNoise,
    Translator,
    available_translators,
    make_translator,
    register_translator,
)
from nesy_maniskill.perception.geometry import (
    backproject,
    box_corners,
    convex_silhouette,
    depth_noise_std,
    oriented_footprint,
    pixel_heights,
    project,
    rect_separation,
)
from nesy_maniskill.perception.registry import translator_description, translator_settings
from nesy_maniskill.perception.soft_relations import BoxEstimates, soft_relations
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState, Relation
from nesy_maniskill.tasks.capture import CameraCapture
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR, sensor_model

K = np.array([[100.0, 0.0, 32.0], [0.0, 100.0, 24.0], [0.0, 0.0, 1.0]])
# a camera 1 m above the origin looking straight down (OpenCV: x right, y down, z forward)
CAM2WORLD = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1.0]])


def _frame(depth=None, seg=None, names=("o0",), ids=(1,)):
    h, w = 48, 64
    return PerceptionFrame(
        rgb=np.zeros((h, w, 3), np.uint8),
        depth=np.ones((h, w), np.float32) if depth is None else depth,
        segmentation=np.zeros((h, w), np.int32) if seg is None else seg,
        intrinsics=K,
        cam2world=CAM2WORLD,
        object_names=names,
        seg_ids=ids,
    )


# ---------------------------------------------------------------------- frames
def test_frame_from_capture_converts_units_and_inverts_the_extrinsics():
    world2cam = np.linalg.inv(CAM2WORLD)
    data = {
        "rgb": torch.zeros(1, 48, 64, 3, dtype=torch.uint8),
        "depth": torch.full((1, 48, 64, 1), 750, dtype=torch.int16),
        "segmentation": torch.ones(1, 48, 64, 1, dtype=torch.int16),
        "intrinsic_cv": torch.tensor(K[None], dtype=torch.float32),
        "extrinsic_cv": torch.tensor(world2cam[None, :3], dtype=torch.float32),
    }
    capture = CameraCapture.from_sensor_data("cam", data, sensor=sensor_model(DEFAULT_SENSOR))
    frame = PerceptionFrame.from_capture(capture, ["a", "b"], {"a": 1, "b": 7})
    assert frame.depth.dtype == np.float32 and frame.depth[0, 0] == pytest.approx(0.75)
    np.testing.assert_allclose(frame.cam2world, CAM2WORLD, atol=1e-6)
    assert frame.seg_ids == (1, 7) and frame.camera == "cam" and frame.env is None
    with pytest.raises(ValueError, match="no segmentation id"):
        PerceptionFrame.from_capture(capture, ["a", "z"], {"a": 1})
    with pytest.raises(ValueError, match="lacks"):
        CameraCapture.from_sensor_data("cam", {"rgb": data["rgb"]}, sensor=sensor_model(DEFAULT_SENSOR))


def test_frame_rejects_mismatched_arrays():
    with pytest.raises(ValueError, match="must match rgb"):
        _frame(depth=np.ones((10, 10), np.float32))
    with pytest.raises(ValueError, match="segmentation ids"):
        _frame(names=("a", "b"), ids=(1,))
    with pytest.raises(ValueError, match="uint8"):
        PerceptionFrame(
            np.zeros((4, 4, 3)), np.ones((4, 4)), np.zeros((4, 4)), K, CAM2WORLD, (), ()
        )


# ---------------------------------------------------------------------- registry
def test_registry_names_and_errors():
    assert {"geometric", "oracle", "noisy"} <= set(available_translators())
    assert isinstance(make_translator("geometric"), GeometricTranslator)
    assert not make_translator("geometric").reads_simulator
    with pytest.raises(ValueError, match=r"unknown translator 'learnt'.*geometric"):
        make_translator("learnt")
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['sigma'\].*logit_std"):
        make_translator("noisy", sigma=1.0)
    with pytest.raises(ValueError, match="takes no settings"):
        make_translator("oracle", seed=1)
    assert "logit_std" in translator_settings("noisy") and translator_settings("oracle") == []
    with pytest.raises(ValueError, match="valid choices"):
        translator_settings("magic")


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"logit_std": -1.0}, "logit_std"),
        ({"flip_prob": 1.5}, "flip probability"),
        ({"flip_prob": {"On": -0.1}}, "flip probability of On"),
        ({"flip_prob": {"Above": 0.1}}, "unknown relation"),
        ({"occlusion": 2.0}, "occlusion"),
        ({"position_std": float("nan")}, "position_std"),
        ({"confidence": 0.0}, "confidence"),
        ({"confidence": float("inf")}, "certain evidence"),
        ({"seed": -3}, "seed"),
    ],
)
def test_malformed_noise_settings_are_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        make_translator("noisy", **settings)


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"base_std": 0.0}, "base_std"),
        ({"min_pixels": 0}, "min_pixels"),
        ({"lo_percentile": 60.0, "hi_percentile": 40.0}, "percentile"),
        ({"occlusion_std": -1.0}, "occlusion_std"),
    ],
)
def test_malformed_geometric_settings_are_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        make_translator("geometric", **settings)


def test_noise_config_reads_flip_mappings():
    cfg = NoiseConfig(flip_prob={"On": 0.2, Relation.CLEAR: 0.1})
    assert cfg.flip(Relation.ON) == 0.2 and cfg.flip(Relation.CLEAR) == 0.1
    assert cfg.flip(Relation.LEFT_OF) == 0.0
    assert NoiseConfig(flip_prob=0.05).flip(Relation.TOUCHING) == 0.05


class _ConstantTranslator(Translator):
    """Believes every atom at a fixed probability (what a model that learnt nothing says)."""

    name = "constant"

    def __init__(self, p: float = 0.5) -> None:
        self.p = p

    def translate(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        n = len(frame.object_names)
        probs = {rel: np.full((n,) if rel.arity == 1 else (n, n), self.p) for rel in Relation}
        for rel in Relation:
            if rel.arity == 2:
                np.fill_diagonal(probs[rel], 0.0)
        return ProbabilisticSymbolicState(frame.object_names, probs)


def test_other_translators_can_register():
    register_translator("constant-test", replace=True)(lambda: _ConstantTranslator(0.3))
    tr = make_translator("constant-test")
    assert tr.translate(_frame()).prob(next(iter(tr.translate(_frame()).items()))[0]) == 0.3
    with pytest.raises(ValueError, match="already registered"):
        register_translator("constant-test")(_ConstantTranslator)
    for bad in ("not a name", "Geometric", "-x", ""):
        with pytest.raises(ValueError, match=r"translator names must match"):
            register_translator(bad)
    with pytest.raises(TypeError, match="dataclass"):
        register_translator("constant-cfg", config=dict)


def test_a_decorated_translator_class_gets_its_name_and_settings_checks():
    @dataclass(frozen=True)
    class ConstantConfig:
        p: float = 0.5

    @register_translator("constant-class", config=ConstantConfig, description="fixed p", replace=True)
    class Constant(_ConstantTranslator):
        def __init__(self, config: ConstantConfig) -> None:
            super().__init__(config.p)

    assert Constant.name == "constant-class" and "constant-class" in available_translators()
    assert translator_description("constant-class") == "fixed p"
    assert make_translator("constant-class", p=0.2).p == 0.2
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['q'\].*valid: \['p'\]"):
        make_translator("constant-class", q=0.2)


# ---------------------------------------------------------------------- sensor noise
def test_sensor_noise_settings_and_effects():
    for bad in ({"rgb_std": -1}, {"depth_std": float("inf")}, {"depth_dropout": 1.0}):
        with pytest.raises(ValueError):
            SensorNoise(**bad)
    frame = _frame()
    assert SensorNoise().apply(frame, np.random.default_rng(0)) is frame
    noisy = SensorNoise(rgb_std=5.0, depth_std=0.01, depth_dropout=0.1).apply(
        frame, np.random.default_rng(0)
    )
    valid = noisy.depth > 0
    assert 0.05 < 1 - valid.mean() < 0.15
    assert noisy.depth[valid].std() == pytest.approx(0.01, rel=0.15)
    assert noisy.rgb.dtype == np.uint8 and noisy.rgb.max() > 0
    assert np.all(frame.depth == 1.0)  # the input frame is left alone


# ---------------------------------------------------------------------- geometry
def test_backprojection_and_projection_round_trip():
    depth = np.full((48, 64), 0.8, np.float32)
    depth[0, 0] = 0.0
    pts = backproject(depth, K, CAM2WORLD)
    assert np.isnan(pts[0, 0]).all()
    np.testing.assert_allclose(pts[1:, 1:, 2], 0.2, atol=1e-6)  # a plane 0.8 m below the camera
    np.testing.assert_allclose(pixel_heights(depth, K, CAM2WORLD)[1:, 1:], 0.2, atol=1e-6)
    uv, z = project(pts[5:7, 9:11].reshape(-1, 3), K, np.linalg.inv(CAM2WORLD))
    np.testing.assert_allclose(uv, [[9.5, 5.5], [10.5, 5.5], [9.5, 6.5], [10.5, 6.5]], atol=1e-9)
    np.testing.assert_allclose(z, 0.8)


def test_silhouette_of_a_box_and_its_area_outside_the_image():
    uv, _ = project(
        box_corners(np.array([0, 0, 0.1]), np.array([0.27, 0.27, 0.0]), 0.0),
        K,
        np.linalg.inv(CAM2WORLD),
    )
    mask, area = convex_silhouette(uv, (48, 64))
    assert area == pytest.approx((100 * 0.27 / 0.9) ** 2, rel=1e-6)  # 30 x 30 pixels
    assert 29**2 <= mask.sum() <= 31**2  # pixel centres inside, up to the rim
    shifted, area2 = convex_silhouette(uv + [40.0, 0.0], (48, 64))
    assert area2 == pytest.approx(area) and shifted.sum() < 0.6 * area


def test_oriented_footprint_recovers_a_turned_rectangle():
    rng = np.random.default_rng(0)
    local = rng.uniform(-0.5, 0.5, (2000, 2)) * [0.2, 0.08]
    yaw = 0.4
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    centre, ext, est_yaw = oriented_footprint(local @ rot.T + [0.3, -0.1], 0.0, 100.0)
    np.testing.assert_allclose(centre, [0.3, -0.1], atol=2e-3)
    np.testing.assert_allclose(ext, [0.2, 0.08], atol=3e-3)
    assert est_yaw == pytest.approx(yaw, abs=0.02)


def test_rect_separation_signs():
    sep = rect_separation(
        np.array([[0, 0], [0.2, 0], [0.05, 0]]),
        np.array([[0.1, 0.1], [0.1, 0.1], [0.1, 0.1]]),
        np.zeros(3),
    )
    assert sep[0, 1] == pytest.approx(0.1) and sep[1, 0] == pytest.approx(0.1)
    assert sep[0, 2] == pytest.approx(-0.05) and sep[0, 0] == 0


def test_depth_noise_estimate_on_a_noisy_slanted_plane():
    rng = np.random.default_rng(0)
    v, u = np.mgrid[0:48, 0:64]
    depth = (0.8 + 0.002 * u + 0.001 * v + rng.normal(0, 0.003, (48, 64))).astype(np.float32)
    seg = np.where(u < 32, 1, 2)
    assert depth_noise_std(depth, seg, np.array([1, 2])) == pytest.approx(0.003, rel=0.1)
    assert depth_noise_std(depth, seg, np.array([9])) == 0.0


# ---------------------------------------------------------------------- soft relations
def _boxes(sigma: float) -> BoxEstimates:
    # a 6 cm cube on a 10 cm box, and a third box 30 cm to the right (-y)
    return BoxEstimates(
        centre_xy=np.array([[0.0, 0.0], [0.005, 0.0], [0.0, -0.3]]),
        extents=np.array([[0.06, 0.06], [0.1, 0.1], [0.1, 0.1]]),
        yaw=np.zeros(3),
        bottom=np.array([0.05, 0.0, 0.0]),
        top=np.array([0.11, 0.05, 0.05]),
        sigma_xy=np.full(3, sigma),
        sigma_top=np.full(3, sigma),
        sigma_bottom=np.full(3, sigma),
    )


def test_soft_relations_of_a_stack():
    p = soft_relations(_boxes(0.003))
    assert p[Relation.ON][0, 1] > 0.99 and p[Relation.ON][1, 0] < 0.01
    assert p[Relation.ON][0, 2] < 0.01 and p[Relation.TOUCHING][0, 1] > 0.99
    assert p[Relation.TOUCHING][0, 2] < 0.01
    assert p[Relation.CLEAR][1] < 0.01 and p[Relation.CLEAR][0] > 0.99
    assert p[Relation.LEFT_OF][1, 2] > 0.99 and p[Relation.LEFT_OF][0, 1] < 0.01  # stacked
    assert p[Relation.CLOSE_TO][0, 1] > 0.99 and p[Relation.CLOSE_TO][0, 2] < 0.01
    for rel in (Relation.CLOSE_TO, Relation.TOUCHING):
        np.testing.assert_allclose(p[rel], p[rel].T)


def test_larger_stds_move_probabilities_toward_one_half():
    sharp, blurred = soft_relations(_boxes(0.003)), soft_relations(_boxes(0.05))
    for rel in Relation:
        u_sharp = 0.5 - np.abs(sharp[rel] - 0.5)
        u_blur = 0.5 - np.abs(blurred[rel] - 0.5)
        off = ~np.eye(3, dtype=bool) if rel.arity == 2 else np.ones(3, bool)
        assert u_blur[off].mean() > u_sharp[off].mean(), rel
