"""Statistics for success rates and paired policy comparisons.

Trials per cell are small (tens), success rates sit near 0 or 1, and every policy runs
the same seeds, so:

* single rates get the Wilson score interval (the Wald interval collapses at 0 % / 100 %);
* paired success is compared with McNemar's *exact* test, a two-sided binomial test on
  the discordant pairs (the chi-square version is unreliable with few discordant pairs),
  and the difference gets Newcombe's square-and-add interval for paired proportions
  (Newcombe 1998, Stat. Med. 17:2635, method 10; the same formula as R's
  ``contingencytables::Newcombe_square_and_add_CI_paired_2x2``);
* paired t-test (``scipy.stats.ttest_rel``) and Cohen's d_z = mean(diff) / sd(diff)
  (the *paired* d, sd with ddof = 1) on per-seed differences, with both defined as "no
  difference" (p = 1, d = 0) when every difference is zero, where scipy returns NaN;
* Cohen's h = 2 asin sqrt(p1) - 2 asin sqrt(p2) for the size of a difference of rates.

Undefined values (too few samples, zero variance with a non-zero mean) are NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def _sps():
    """``scipy.stats``, imported on first use: it takes seconds, and ``nesy-maniskill
    report --help`` (which imports this module) should not."""
    from scipy import stats

    return stats


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    return float(_sps().norm.ppf(0.5 + confidence / 2))


def wilson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (nan, nan) for ``n == 0``."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return (math.nan, math.nan)
    z = _z(confidence)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mean_sd(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1); NaN where undefined."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return (math.nan, math.nan)
    return (float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else math.nan)


def percentile(values: Sequence[float], q: float) -> float:
    x = np.asarray(values, dtype=np.float64)
    return float(np.percentile(x, q)) if x.size else math.nan


def _paired(a: Sequence[float], b: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples must be 1-D of equal length, got {x.shape} and {y.shape}")
    return x, y


def _binary(a: Sequence[bool], b: Sequence[bool]) -> tuple[np.ndarray, np.ndarray]:
    x, y = _paired(a, b)
    if not (np.isin(x, (0, 1)).all() and np.isin(y, (0, 1)).all()):
        raise ValueError("paired success outcomes must be booleans or 0/1")
    return x.astype(bool), y.astype(bool)


def discordant(a: Sequence[bool], b: Sequence[bool]) -> tuple[int, int]:
    """(# pairs where only ``a`` succeeded, # pairs where only ``b`` did)."""
    x, y = _binary(a, b)
    return int(np.sum(x & ~y)), int(np.sum(~x & y))


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> float:
    """Two-sided exact McNemar p-value: binomial test of the discordant pairs at 1/2."""
    only_a, only_b = discordant(a, b)
    if only_a + only_b == 0:
        return 1.0
    return float(_sps().binomtest(only_a, only_a + only_b, 0.5).pvalue)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given.

    A report tests one reference against every baseline at once; Holm controls the chance of
    any false claim among them and rejects at least what Bonferroni does.
    """
    p = np.asarray(pvalues, dtype=float)
    order = np.argsort(p)
    scaled = (p.size - np.arange(p.size)) * p[order]
    adjusted = np.empty(p.size)
    adjusted[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return adjusted.tolist()


def paired_ttest(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """(t, two-sided p) of the paired t-test; (0, 1) when all differences are zero."""
    x, y = _paired(a, b)
    if x.size < 2:
        return (math.nan, math.nan)
    d = x - y
    if np.all(d == 0):
        return (0.0, 1.0)
    if np.all(d == d[0]):  # constant non-zero difference: t is infinite, undefined here
        return (math.nan, math.nan)
    res = _sps().ttest_rel(x, y)
    return (float(res.statistic), float(res.pvalue))


def cohens_h(p1: float, p2: float) -> float:
    """Cohen's h = 2 asin sqrt(p1) - 2 asin sqrt(p2) (0.2 small, 0.5 medium, 0.8 large)."""
    for p in (p1, p2):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"proportions must lie in [0, 1], got {p}")
    return 2 * math.asin(math.sqrt(p1)) - 2 * math.asin(math.sqrt(p2))


def cohens_dz(a: Sequence[float], b: Sequence[float]) -> float:
    """Paired Cohen's d (d_z): mean(a - b) / sd(a - b), sd with ddof = 1; 0 if all diffs are 0."""
    x, y = _paired(a, b)
    if x.size < 2:
        return math.nan
    d = x - y
    sd = float(d.std(ddof=1))
    if sd == 0.0:
        return 0.0 if float(d.mean()) == 0.0 else math.nan
    return float(d.mean()) / sd


def paired_diff_ci(
    a: Sequence[bool], b: Sequence[bool], confidence: float = 0.95
) -> tuple[float, float, float]:
    """(difference of success rates a - b, lower, upper): Newcombe's paired square-and-add."""
    x, y = _binary(a, b)
    n = x.size
    if n == 0:
        return (math.nan, math.nan, math.nan)
    both, only_a = int(np.sum(x & y)), int(np.sum(x & ~y))
    only_b, neither = int(np.sum(~x & y)), int(np.sum(~x & ~y))
    p1, p2 = (both + only_a) / n, (both + only_b) / n
    l1, u1 = wilson(both + only_a, n, confidence)
    l2, u2 = wilson(both + only_b, n, confidence)
    margins = (both + only_a) * (only_b + neither) * (both + only_b) * (only_a + neither)
    phi = 0.0
    if margins > 0:
        cross = both * neither - only_a * only_b
        # continuity-corrected correlation of the two rates, as in Newcombe's method 10
        if cross > n / 2:
            phi = (cross - n / 2) / math.sqrt(margins)
        elif cross < 0:
            phi = cross / math.sqrt(margins)
    diff = p1 - p2
    lower = diff - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    upper = diff + math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2))
    return (diff, max(-1.0, lower), min(1.0, upper))


@dataclass(frozen=True)
class PairedComparison:
    """Policy ``a`` against baseline ``b`` on the seeds both ran."""

    pairs: int
    rate_a: float
    rate_b: float
    diff: float
    ci95: tuple[float, float]
    p_mcnemar: float
    p_ttest: float
    cohens_h: float
    cohens_d: float  # d_z of the per-seed success differences


def compare_success(a: Sequence[bool], b: Sequence[bool]) -> PairedComparison:
    """Every paired statistic of two policies' per-seed successes (same seed order)."""
    x, y = _binary(a, b)
    if x.size == 0:
        nan = math.nan
        return PairedComparison(0, nan, nan, nan, (nan, nan), nan, nan, nan, nan)
    diff, lo, hi = paired_diff_ci(x, y)
    ra, rb = float(x.mean()), float(y.mean())
    return PairedComparison(
        pairs=int(x.size), rate_a=ra, rate_b=rb, diff=diff, ci95=(lo, hi),
        p_mcnemar=mcnemar_exact(x, y), p_ttest=paired_ttest(x, y)[1],
        cohens_h=cohens_h(ra, rb), cohens_d=cohens_dz(x, y),
    )
