"""Intervals and tests for success rates: the one home of the statistics the experiments and benchmarks report.

Plain Python (``math``) on counts or on per-seed rates; the t quantile imports scipy when it is asked for.
"""

from __future__ import annotations

import math

__all__ = [
    "Z95",
    "wilson",
    "two_proportion",
    "two_proportion_p",
    "detectable",
    "t_quantile",
    "mean_interval",
    "welch_interval",
    "Z80",
    "grasps_to_detect",
    "seeds_to_detect",
]

#: the two-sided 95 % quantile of the standard normal
Z95 = 1.959963984540054
#: the standard normal's 80 % quantile (80 % power)
Z80 = 0.8416212335729143


def wilson(k: float, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of ``k`` successes in ``n`` trials (``(nan, nan)`` for ``n == 0``)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def two_proportion(k1: float, n1: int, k2: float, n2: int) -> tuple[float, float]:
    """``(p1 - p2, z)`` of the pooled two-proportion z-test."""
    p1, p2 = k1 / n1, k2 / n2
    p = (k1 + k2) / (n1 + n2)
    se = math.sqrt(max(p * (1 - p) * (1 / n1 + 1 / n2), 1e-12))
    return p1 - p2, (p1 - p2) / se


def two_proportion_p(k1: float, n1: int, k2: float, n2: int) -> float:
    """Two-sided p-value of the pooled two-proportion z-test."""
    _, z = two_proportion(k1, n1, k2, n2)
    return math.erfc(abs(z) / math.sqrt(2))


def detectable(p: float, n1: int, n2: int) -> float:
    """The smallest difference a two-sided 5 % two-proportion test detects with 80 % power around rate ``p``."""
    se = math.sqrt(max(p * (1 - p), 1e-6) * (1 / n1 + 1 / n2))
    return (Z95 + Z80) * se


def t_quantile(df: float, q: float = 0.975) -> float:
    """Quantile ``q`` of Student's t with ``df`` degrees of freedom (scipy, imported here only)."""
    from scipy.stats import t

    return float(t.ppf(q, df))


def mean_interval(values: list[float]) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of per-seed values with its 95 % t-interval (``lo = hi = nan`` for one)."""
    n = len(values)
    m = sum(values) / n
    if n < 2:
        return m, math.nan, math.nan
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    h = t_quantile(n - 1) * sd / math.sqrt(n)
    return m, m - h, m + h


def welch_interval(a: list[float], b: list[float]) -> tuple[float, float, float]:
    """``(mean(a) - mean(b), lo, hi)``: the 95 % Welch interval of a difference of per-seed means (two or more
    values on each side; ``nan`` bounds otherwise)."""
    ma, mb = sum(a) / len(a), sum(b) / len(b)
    if len(a) < 2 or len(b) < 2:
        return ma - mb, math.nan, math.nan
    va = sum((v - ma) ** 2 for v in a) / (len(a) - 1) / len(a)
    vb = sum((v - mb) ** 2 for v in b) / (len(b) - 1) / len(b)
    se = math.sqrt(va + vb)
    if se == 0:
        return ma - mb, ma - mb, ma - mb
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    h = t_quantile(df) * se
    return ma - mb, ma - mb - h, ma - mb + h


def grasps_to_detect(p1: float, p2: float) -> float:
    """Grasps per arm at which a two-sided 5 % test of two proportions detects rates ``p1`` against ``p2`` with 80 %
    power (unpooled normal approximation; ``inf`` when they are equal)."""
    d = abs(p1 - p2)
    if d == 0:
        return math.inf
    return (Z95 + Z80) ** 2 * (p1 * (1 - p1) + p2 * (1 - p2)) / d**2


def seeds_to_detect(a: list[float], b: list[float], d: float) -> float:
    """Seeds per arm at which a two-sided 5 % comparison of per-seed means detects a difference ``d`` with 80 %
    power, from the seed-to-seed variances of ``a`` and ``b`` (two or more values each; ``nan`` otherwise; normal
    approximation, so a t-test needs one or two more)."""
    if len(a) < 2 or len(b) < 2:
        return math.nan
    if d == 0:
        return math.inf
    ma, mb = sum(a) / len(a), sum(b) / len(b)
    va = sum((v - ma) ** 2 for v in a) / (len(a) - 1)
    vb = sum((v - mb) ** 2 for v in b) / (len(b) - 1)
    return (Z95 + Z80) ** 2 * (va + vb) / d**2
