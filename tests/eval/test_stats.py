import itertools
import math

import numpy as np
import pytest
from scipy import stats as sps

from nesy_maniskill.eval import stats


@pytest.mark.parametrize("k,n", [(0, 5), (3, 10), (8, 10), (10, 10), (47, 50), (1, 1)])
def test_wilson_matches_scipy(k, n):
    ci = sps.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert stats.wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_wilson_hand_value_and_errors():
    # p = 0.8, n = 10, z = 1.959964: centre 0.71676, half-width 0.22658
    assert stats.wilson(8, 10) == pytest.approx((0.49016, 0.94332), abs=1e-5)
    assert all(math.isnan(v) for v in stats.wilson(0, 0))
    with pytest.raises(ValueError, match="successes <= n"):
        stats.wilson(4, 3)
    with pytest.raises(ValueError, match="confidence"):
        stats.wilson(1, 3, confidence=1.5)


def test_mean_sd():
    assert stats.mean_sd([1, 2, 3, 6]) == pytest.approx((3.0, np.std([1, 2, 3, 6], ddof=1)))
    assert math.isnan(stats.mean_sd([4.0])[1])
    assert all(math.isnan(v) for v in stats.mean_sd([]))


def test_mcnemar_exact_against_hand_binomial():
    # 6 pairs only a succeeded, 16 only b: p = 2 * P(X <= 6), X ~ Bin(22, 1/2)
    a = [1] * 59 + [1] * 6 + [0] * 16 + [0] * 80
    b = [1] * 59 + [0] * 6 + [1] * 16 + [0] * 80
    hand = 2 * sum(math.comb(22, i) for i in range(7)) / 2**22
    assert stats.mcnemar_exact(a, b) == pytest.approx(hand, rel=1e-12)
    assert stats.discordant(a, b) == (6, 16)
    assert stats.mcnemar_exact([1, 0, 1], [1, 0, 1]) == 1.0
    # all 5 discordant pairs one way: 2 / 2**5
    assert stats.mcnemar_exact([1] * 5, [0] * 5) == pytest.approx(2 / 32)


def test_mcnemar_rejects_non_binary_and_unpaired():
    with pytest.raises(ValueError, match="0/1"):
        stats.mcnemar_exact([0.5, 1], [1, 1])
    with pytest.raises(ValueError, match="equal length"):
        stats.mcnemar_exact([1, 0], [1])


def test_paired_ttest_matches_scipy_and_is_nan_safe():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=20), rng.normal(size=20)
    ref = sps.ttest_rel(x, y)
    assert stats.paired_ttest(x, y) == pytest.approx((ref.statistic, ref.pvalue))
    assert stats.paired_ttest([1, 0, 1], [1, 0, 1]) == (0.0, 1.0)  # scipy gives NaN here
    assert all(math.isnan(v) for v in stats.paired_ttest([1, 1, 1], [0, 0, 0]))
    assert all(math.isnan(v) for v in stats.paired_ttest([1], [0]))


def test_cohens_h_and_paired_d():
    assert stats.cohens_h(0.5, 0.5) == 0.0
    assert stats.cohens_h(1.0, 0.0) == pytest.approx(math.pi)
    assert stats.cohens_h(0.94, 0.86) == pytest.approx(2 * math.asin(0.94**0.5) - 2 * math.asin(0.86**0.5))
    # diffs 1, 0, 1, 0: mean 0.5, sd (ddof 1) = sqrt(1/3)
    assert stats.cohens_dz([1, 1, 1, 0], [0, 1, 0, 0]) == pytest.approx(0.5 / math.sqrt(1 / 3))
    assert stats.cohens_dz([1, 0], [1, 0]) == 0.0
    assert math.isnan(stats.cohens_dz([1, 1], [0, 0]))
    with pytest.raises(ValueError, match="proportions"):
        stats.cohens_h(1.2, 0.5)


def test_paired_diff_ci_matches_published_newcombe():
    # Fagerland, Lydersen & Laake, paired 2x2 [[59, 6], [16, 80]]: -0.0621 (-0.1186 to -0.0046),
    # the value R's contingencytables package tests its square-and-add interval against
    a = [1] * 59 + [1] * 6 + [0] * 16 + [0] * 80
    b = [1] * 59 + [0] * 6 + [1] * 16 + [0] * 80
    diff, lo, hi = stats.paired_diff_ci(a, b)
    assert (diff, lo, hi) == pytest.approx((-0.0621, -0.1186, -0.0046), abs=5e-5)


def test_paired_diff_ci_brackets_the_difference_on_every_small_table():
    for outcome in itertools.product([(1, 1), (1, 0), (0, 1), (0, 0)], repeat=5):
        a, b = zip(*outcome, strict=True)
        diff, lo, hi = stats.paired_diff_ci(a, b)
        assert -1.0 <= lo <= diff <= hi <= 1.0
    assert stats.paired_diff_ci([1] * 4, [1] * 4)[1:] != (0.0, 0.0)  # no discordance, still uncertain


def test_compare_success_combines_all():
    a, b = [1, 1, 1, 1, 0, 1], [1, 0, 0, 1, 0, 1]
    c = stats.compare_success(a, b)
    assert c.pairs == 6 and c.rate_a == pytest.approx(5 / 6) and c.rate_b == pytest.approx(3 / 6)
    assert c.diff == pytest.approx(2 / 6)
    assert c.p_mcnemar == pytest.approx(0.5)  # 2 discordant pairs, both one way
    assert c.p_ttest == pytest.approx(sps.ttest_rel(a, b).pvalue)
    assert c.cohens_h == pytest.approx(stats.cohens_h(5 / 6, 0.5))
    assert c.ci95[0] < c.diff < c.ci95[1]
    assert stats.compare_success([], []).pairs == 0


def test_holm_against_hand_values():
    # sorted 0.01, 0.03, 0.04, 0.2 times 4, 3, 2, 1 = 0.04, 0.09, 0.08, 0.2; running max keeps 0.09
    assert stats.holm([0.01, 0.04, 0.03, 0.2]) == pytest.approx([0.04, 0.09, 0.09, 0.2])
    assert stats.holm([0.6, 0.5]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert stats.holm([0.02]) == pytest.approx([0.02])
    assert stats.holm([]) == []
