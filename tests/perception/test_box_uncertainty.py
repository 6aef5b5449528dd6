"""The one box-uncertainty model both box translators (``geometric``, ``rgbd``) share."""

from dataclasses import fields

import numpy as np
import pytest

from nesy_maniskill.perception.box_uncertainty import BoxUncertaintyConfig, bottom_std
from nesy_maniskill.perception.geometric import GeometricConfig
from nesy_maniskill.perception.rgbd.translator import RGBDConfig


def test_both_translators_take_the_box_settings_by_the_same_names():
    shared = {f.name for f in fields(BoxUncertaintyConfig)}
    for config in (GeometricConfig, RGBDConfig):
        assert issubclass(config, BoxUncertaintyConfig)
        assert shared <= {f.name for f in fields(config)}
        assert config(snap_tol=0.05, full_pixels=80).snap_tol == 0.05
    assert GeometricConfig().base_std == 0.0015 and RGBDConfig().base_std == 0.002


@pytest.mark.parametrize("config", [GeometricConfig, RGBDConfig])
@pytest.mark.parametrize(
    "settings, message",
    [({"base_std": 0.0}, "base_std"), ({"full_pixels": 0}, "full_pixels"),
     ({"hidden_extent": -0.1}, "hidden_extent"), ({"bottom_occluded_share": 1.5}, "bottom_occluded_share"),
     ({"pixel_std": float("nan")}, "pixel_std")],
)
def test_malformed_box_settings_are_refused_by_both(config, settings, message):
    with pytest.raises(ValueError, match=message):
        config(**settings)


def test_the_stds_grow_with_what_is_hidden():
    cfg = BoxUncertaintyConfig(full_pixels=160)
    meas = cfg.measurement_std(px=0.001, sigma_depth=0.0005, n_pixels=cfg.full_pixels)
    assert meas == pytest.approx(np.sqrt(cfg.base_std**2 + (cfg.pixel_std * 0.001) ** 2 + 0.0005**2))
    assert cfg.measurement_std(0.001, 0.0005, cfg.full_pixels // 4) == pytest.approx(2 * meas)
    seen = cfg.position_std(meas, visibility=1.0, length=0.05, truncated=0.0)
    assert seen == pytest.approx(meas)
    assert cfg.position_std(meas, 0.5, 0.05, 0.0) > seen and cfg.position_std(meas, 1.0, 0.05, 0.2) > seen
    assert bottom_std(meas, 0.0) == pytest.approx(meas) and bottom_std(meas, 0.02) > meas
    assert cfg.snaps(gap=0.01, low_occluded=0.0) and cfg.snaps(0.1, 0.5) and not cfg.snaps(0.1, 0.0)


def test_a_box_covariance_holds_its_stds_and_a_yaw_from_its_long_side():
    from nesy_maniskill.perception.box_uncertainty import box_covariance

    cov = box_covariance(0.004, 0.002, 0.006, 0.1)
    np.testing.assert_allclose(np.sqrt(np.diag(cov))[:3], [0.004, 0.004, np.hypot(0.002, 0.006) / 2])
    assert np.sqrt(cov[3, 3]) == pytest.approx(np.sqrt(2) * 0.004 / 0.1)
    assert np.sqrt(box_covariance(0.05, 0.0, 0.0, 0.01)[3, 3]) == pytest.approx(np.pi / np.sqrt(12))  # no better than a guess


def test_the_unseen_far_side_widens_a_box_along_the_view_only():
    from nesy_maniskill.perception.box_uncertainty import box_covariance

    cov = box_covariance(0.004, 0.002, 0.002, 0.1, view_xy=np.array([0.0, 2.0]), far_side=0.01)
    assert cov[0, 0] == pytest.approx(0.004**2)  # across the view: as seen
    assert cov[1, 1] == pytest.approx(0.004**2 + 0.01**2)  # along it: the far side unseen
    assert cov[0, 1] == pytest.approx(0.0)
    turned = box_covariance(0.004, 0.002, 0.002, 0.1, view_xy=np.array([1.0, 1.0]), far_side=0.01)
    assert turned[0, 1] == pytest.approx(0.01**2 / 2) and np.trace(turned) == pytest.approx(np.trace(cov))
