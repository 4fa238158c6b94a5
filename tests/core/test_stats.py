"""``intermash_core.stats`` against independent computations (scipy's tests and intervals, a t table)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from intermash_core import stats


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (30, 100), (176, 176), (61, 352)])
def test_wilson_is_scipys_wilson_interval(k, n):
    ci = sps.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert stats.wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    assert all(math.isnan(x) for x in stats.wilson(0, 0))


def test_the_two_proportion_test_is_the_uncorrected_chi_square_test():
    for k1, n1, k2, n2 in [(60, 100, 45, 100), (230, 352, 200, 352), (5, 40, 9, 44)]:
        table = np.array([[k1, n1 - k1], [k2, n2 - k2]])
        p = sps.chi2_contingency(table, correction=False).pvalue
        assert stats.two_proportion_p(k1, n1, k2, n2) == pytest.approx(p, rel=1e-9)
        assert stats.two_proportion(k1, n1, k2, n2)[0] == pytest.approx(k1 / n1 - k2 / n2)


def test_t_quantiles_match_the_table():
    for df, q in [
        (1, 12.706),
        (2, 4.303),
        (4, 2.776),
        (10, 2.228),
        (30, 2.042),
    ]:  # two-sided 95 % critical values
        assert stats.t_quantile(df) == pytest.approx(q, abs=5e-4)


def test_mean_and_welch_intervals_are_scipys():
    a, b = [0.61, 0.55, 0.70], [0.40, 0.52, 0.47, 0.44]
    m, lo, hi = stats.mean_interval(a)
    ci = sps.t.interval(0.95, len(a) - 1, loc=np.mean(a), scale=sps.sem(a))
    assert (m, lo, hi) == pytest.approx((np.mean(a), *ci), abs=1e-12)
    assert math.isnan(stats.mean_interval([0.5])[1])
    d, lo, hi = stats.welch_interval(a, b)
    ref = sps.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    assert (d, lo, hi) == pytest.approx((np.mean(a) - np.mean(b), ref.low, ref.high), abs=1e-9)


def test_the_detectable_difference_has_80_percent_power():
    """At the detectable difference, a two-sided 5 % z-test rejects with probability 0.8 (normal approximation,
    computed here from the normal CDF)."""
    p, n = 0.5, 352
    d = stats.detectable(p, n, n)
    se = math.sqrt(p * (1 - p) * 2 / n)
    power = 1 - sps.norm.cdf(1.959964 - d / se) + sps.norm.cdf(-1.959964 - d / se)
    assert power == pytest.approx(0.8, abs=1e-3)


def test_the_grasps_and_seeds_to_detect_give_80_percent_power():
    """At the returned sizes a two-sided 5 % z-test of the difference has power 0.8 (the power computed here from
    the normal CDF with the unpooled standard error); equal rates need infinitely many, one seed cannot tell."""

    def power(d, se):
        return 1 - sps.norm.cdf(1.959964 - d / se) + sps.norm.cdf(-1.959964 - d / se)

    for p1, p2 in [(0.30, 0.20), (0.05, 0.02), (0.64, 0.58)]:
        n = stats.grasps_to_detect(p1, p2)
        assert power(abs(p1 - p2), math.sqrt((p1 * (1 - p1) + p2 * (1 - p2)) / n)) == pytest.approx(
            0.8, abs=2e-3
        )
    assert stats.grasps_to_detect(0.3, 0.3) == math.inf
    a, b, d = [0.10, 0.14, 0.12], [0.05, 0.09, 0.04], 0.03
    n = stats.seeds_to_detect(a, b, d)
    se = math.sqrt((np.var(a, ddof=1) + np.var(b, ddof=1)) / n)
    assert power(d, se) == pytest.approx(0.8, abs=2e-3)
    assert math.isnan(stats.seeds_to_detect([0.1], b, d)) and stats.seeds_to_detect(a, b, 0) == math.inf
