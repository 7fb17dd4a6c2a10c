"""Confidence intervals that stay inside a metric's domain (campaign statistics).

A Student-t interval of a mean is symmetric, so on a skewed positive metric (position 1-sigma, km)
or a fraction near 0 or 1 (custody) it crosses the domain's edge: ``101 [-50, 252]`` km cannot be.
Here each metric declares its :class:`Domain` and gets an interval of its mean that respects it:

- ``positive`` (> 0: km, s, NEES, information traces): bias-corrected and accelerated (BCa)
  bootstrap of the arithmetic mean (:func:`scipy.stats.bootstrap`), which lies within the sample's
  range, hence above zero;
- ``fraction`` (in [0, 1]: custody): the Wilson score interval of the mean fraction with the number
  of runs as trials. A quantity in [0, 1] with mean p has variance at most p (1 - p), so this is
  the widest (binomial) case: honest for small campaigns, never outside [0, 1];
- ``real`` (any sign: paired differences): the BCa bootstrap of the mean.

Paired comparisons stay paired: the differences (and log ratios) are taken per seed index first,
and the resampling is over those per-seed values. The bootstrap is seeded (:data:`BOOTSTRAP_SEED`),
so the same runs give the same intervals on any machine.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

LEVEL: float = 0.95
"""Two-sided confidence level of every interval."""
BOOTSTRAP_RESAMPLES: int = 9999
"""Bootstrap resamples per interval (BCa needs a few thousand for stable 2.5% tails)."""
BOOTSTRAP_SEED: int = 20240601
"""Seed of the bootstrap's generator: intervals are reproducible."""


class Domain(str, Enum):
    """Where a metric's values live."""

    POSITIVE = "positive"
    FRACTION = "fraction"
    REAL = "real"


@dataclass(frozen=True)
class Interval:
    """Sample statistics of n values and a ``LEVEL`` confidence interval of their mean.

    ``low``/``high`` are nan when n < 2 (no spread to speak of); ``method`` names how they were made.
    """

    n: int
    mean: float
    std: float
    low: float
    high: float
    method: str


def mean_interval(values: Sequence[float], domain: Domain = Domain.REAL) -> Interval:
    """Mean, sample std and a domain-respecting interval of the mean of finite ``values``.

    Raises ValueError when a value is not finite or outside ``domain`` (callers drop such runs and
    say so before calling).
    """
    x = np.asarray(values, dtype=float)
    n = int(x.size)
    if n and not np.isfinite(x).all():
        raise ValueError("values must be finite")
    if domain is Domain.POSITIVE and n and (x <= 0).any():
        raise ValueError("positive metric with a value <= 0")
    if domain is Domain.FRACTION and n and ((x < 0) | (x > 1)).any():
        raise ValueError("fraction outside [0, 1]")
    if n == 0:
        return Interval(0, math.nan, math.nan, math.nan, math.nan, "none")
    mean = float(x.mean())
    if n < 2:
        return Interval(1, mean, math.nan, math.nan, math.nan, "none")
    std = float(x.std(ddof=1))
    if domain is Domain.FRACTION:
        low, high = wilson(mean, n)
        return Interval(n, mean, std, low, high, "wilson")
    low, high, method = _bootstrap_mean(x)
    return Interval(n, mean, std, low, high, method)


def wilson(p: float, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Wilson score interval of a proportion ``p`` observed over ``n`` trials; inside [0, 1]."""
    from scipy import stats

    z = float(stats.norm.ppf(0.5 + level / 2))
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(max(p * (1.0 - p), 0.0) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _bootstrap_mean(x: np.ndarray) -> tuple[float, float, str]:
    """BCa bootstrap interval of the mean (percentile when BCa is undefined); a point when x is constant."""
    from scipy import stats

    if float(np.ptp(x)) == 0.0:
        return float(x[0]), float(x[0]), "constant"
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa's degenerate-sample warning: the fallback handles it
            res = stats.bootstrap(
                (x,), np.mean, confidence_level=LEVEL, n_resamples=BOOTSTRAP_RESAMPLES, method=method,
                rng=np.random.default_rng(BOOTSTRAP_SEED), vectorized=True,
            )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(low) and math.isfinite(high):
            # Resampled means lie in [min x, max x]; clip the last ulp BCa's interpolation may add.
            return max(low, float(x.min())), min(high, float(x.max())), method.lower()
    return math.nan, math.nan, "none"


def paired_difference(a: Sequence[float], b: Sequence[float]) -> Interval:
    """Interval of the mean of the per-seed differences ``a[i] - b[i]`` (the pairs resampled together)."""
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a_.shape != b_.shape:
        raise ValueError("paired values need the same length")
    return mean_interval(a_ - b_, Domain.REAL)


def paired_ratio(a: Sequence[float], b: Sequence[float]) -> Interval | None:
    """Geometric-mean ratio ``a/b`` over pairs with a Student-t interval of the mean log ratio.

    The interval is symmetric in log space, so its back-transform is positive. None unless every
    value of both samples is positive.
    """
    from scipy import stats

    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a_.size == 0 or a_.shape != b_.shape or (a_ <= 0).any() or (b_ <= 0).any():
        return None
    logs = np.log(a_ / b_)
    n = int(logs.size)
    centre = float(logs.mean())
    if n < 2:
        return Interval(1, math.exp(centre), math.nan, math.nan, math.nan, "none")
    half = float(stats.t.ppf(0.5 + LEVEL / 2, n - 1)) * float(logs.std(ddof=1)) / math.sqrt(n)
    return Interval(n, math.exp(centre), math.nan, math.exp(centre - half), math.exp(centre + half), "log-t")
