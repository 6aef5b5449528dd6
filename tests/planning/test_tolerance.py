"""The grasp and placement odds against hand-computed cases."""

import numpy as np
import pytest
from scipy.stats import norm

from nesy_maniskill.planning.tolerance import (
    Gripper,
    grasp_odds,
    half_width_across,
    height_probability,
    in_hand_variance,
    lateral_probability,
    place_probability,
)
from nesy_maniskill.symbolic.atoms import ObjectEstimate, diagonal_covariance

HAND = Gripper(max_opening=0.08, pad_half_width=0.011, tip_below_tcp=0.01)


def estimate(size=(0.05, 0.07, 0.06), stds=(0.001, 0.001, 0.001, 0.01), yaw=0.0, z=0.03):
    return ObjectEstimate("a", (0.1, 0.0, z), size, yaw, covariance=diagonal_covariance(*stds))


def tcp_z(est, depth=0.025, tip=0.01):
    return est.position[2] + est.size[2] / 2 - depth  # a tall object's grasp height


def test_a_centred_estimate_with_a_small_covariance_is_near_certain():
    est = estimate()
    odds = grasp_odds(est, 0.0, tcp_z(est), HAND)
    assert odds.lateral > 0.999 and odds.height > 0.999 and odds.probability > 0.999


def test_an_object_wider_than_the_opening_is_never_grasped():
    est = estimate(size=(0.085, 0.09, 0.06), stds=(0.0, 0.0, 0.0, 0.0))
    assert grasp_odds(est, 0.0, tcp_z(est), HAND).probability == 0.0
    assert lateral_probability((0.045, 0.05), 0.0, 0.08, 0.011, 1e-6) == 0.0


def test_the_slack_against_the_normal_distribution():
    # 5 cm across in an 8 cm opening: 1.5 cm of slack each side; std 1 cm across the
    # closing direction (x), none in yaw: P(|e| < 1.5 cm) = 2 Phi(1.5) - 1
    est = estimate(stds=(0.01, 0.002, 0.0, 0.0))
    odds = grasp_odds(est, 0.0, tcp_z(est), HAND)
    assert odds.lateral == pytest.approx(2 * norm.cdf(1.5) - 1, abs=1e-9)
    # closing along y instead: the 7 cm side across (5 mm slack), y's 2 mm std
    odds_y = grasp_odds(est, np.pi / 2, tcp_z(est), HAND)
    assert odds_y.lateral == pytest.approx(2 * norm.cdf(0.005 / 0.002) - 1, abs=1e-9)
    # an unknown error is no number at all
    assert grasp_odds(ObjectEstimate("a", (0, 0, 0.03), (0.05, 0.05, 0.06)), 0.0, 0.0, HAND) is None


def test_a_yaw_error_widens_the_footprint_across_the_fingers():
    # turned by 0.1 rad, a 5 x 7 cm box's far corner leaves the pads' strip: the edge
    # through the strip's side sets the width, (a + t sin) / cos
    a, b, t, turn = 0.025, 0.035, 0.011, 0.1
    assert half_width_across((a, b), turn, t) == pytest.approx((a + t * np.sin(turn)) / np.cos(turn))
    # a short side along the fingers: the whole corner lies within the strip
    assert half_width_across((a, 0.005), turn, t) == pytest.approx(a * np.cos(turn) + 0.005 * np.sin(turn))
    # a quarter turn puts the other side across; half a turn is the same box
    assert half_width_across((a, b), np.pi / 2, t) == pytest.approx(b)
    assert half_width_across((a, b), np.pi + turn, t) == pytest.approx(half_width_across((a, b), turn, t))
    still = grasp_odds(estimate(stds=(0.006, 0.001, 0.0, 0.0)), 0.0, 0.045, HAND).lateral
    turning = grasp_odds(estimate(stds=(0.006, 0.001, 0.0, 0.2)), 0.0, 0.045, HAND).lateral
    assert turning < still - 0.01
    # against a Monte Carlo of the same model
    rng = np.random.default_rng(0)
    e, d = rng.normal(0, 0.006, 200_000), rng.normal(0, 0.2, 200_000)
    mc = np.mean(np.abs(e) + half_width_across((a, b), d, t) <= 0.04)
    assert turning == pytest.approx(mc, abs=0.005)


def test_a_round_footprint_does_not_widen_with_its_unknown_yaw():
    # perception's uniform half turn for a cylinder, and that fused with a second such look
    for yaw_var in (np.pi**2 / 12, np.pi**2 / 24):
        can = estimate(size=(0.068, 0.068, 0.10), stds=(0.002, 0.002, 0.0, np.sqrt(yaw_var)), z=0.05)
        odds = grasp_odds(can, 0.3, tcp_z(can), HAND)
        assert odds.lateral == pytest.approx(2 * norm.cdf(0.006 / 0.002) - 1, abs=1e-9)
    # a square box whose yaw is known within a few degrees is not round: its turn counts
    def cube(yaw):
        return estimate(size=(0.058, 0.058, 0.058), stds=(0.004, 0.004, 0.0, 0.05), yaw=yaw, z=0.029)

    square = grasp_odds(cube(0.0), 0.0, 0.033, HAND).lateral
    turned = grasp_odds(cube(0.2), 0.0, 0.033, HAND).lateral
    assert square == pytest.approx(2 * norm.cdf(0.011 / 0.004) - 1, abs=0.005)  # less a little for the yaw spread
    assert square < 2 * norm.cdf(0.011 / 0.004) - 1
    slack = 0.04 - (0.029 + 0.011 * np.sin(0.2)) / np.cos(0.2)  # the edge leaves the pads' strip
    assert turned == pytest.approx(2 * norm.cdf(slack / 0.004) - 1, abs=0.01) and turned < square - 0.02


def test_the_tips_must_end_between_the_support_and_the_top():
    # tips 5 mm above the bottom, 15 mm below the top, z std 5 mm
    p = height_probability(0.0, 0.02, 0.005, 0.005**2)
    assert p == pytest.approx(norm.cdf(1.0) - norm.cdf(-3.0))
    assert height_probability(0.0, 0.02, 0.005, 0.0) == 1.0


def test_in_hand_error_keeps_only_the_part_along_the_fingers():
    est = estimate(stds=(0.01, 0.002, 0.0, 0.0))
    assert in_hand_variance(est, 0.0) == pytest.approx(0.002**2)
    assert in_hand_variance(est, np.pi / 2) == pytest.approx(0.01**2)


def test_placement_lands_on_the_support_top():
    support = ObjectEstimate("b", (0.0, 0.0, 0.03), (0.06, 0.10, 0.06), 0.0,
                             covariance=diagonal_covariance(0.01, 0.01, 0.001, 0.0))
    # along x: 3 cm half-side, the support's 1 cm and the in-hand 1 cm (closing along y
    # puts the finger faces along x) add up
    sx = np.hypot(0.01, 0.01)
    p = place_probability(0.01**2, np.pi / 2, support)
    assert p == pytest.approx((2 * norm.cdf(0.03 / sx) - 1) * (2 * norm.cdf(0.05 / 0.01) - 1))
    # aimed off centre by 2 cm along x
    off = place_probability(0.0, 0.0, support, offset=(0.02, 0.0))
    assert off == pytest.approx((norm.cdf(0.01 / 0.01) - norm.cdf(-0.05 / 0.01)) * (2 * norm.cdf(5.0) - 1))
    assert place_probability(0.0, 0.0, ObjectEstimate("b", (0, 0, 0), (0.1, 0.1, 0.1))) is None
