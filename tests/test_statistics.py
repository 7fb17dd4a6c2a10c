"""Campaign intervals: inside the metric's domain, reproducible, paired, with honest coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.campaign.statistics import Domain, mean_interval, paired_difference, paired_ratio, wilson

positive = st.floats(min_value=1e-6, max_value=1e9, allow_nan=False, allow_infinity=False)
fraction = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)


@settings(max_examples=15, deadline=None)
@given(st.lists(positive, min_size=2, max_size=25))
def test_positive_metric_interval_stays_positive_and_brackets_the_mean(values: list[float]) -> None:
    got = mean_interval(values, Domain.POSITIVE)
    assert got.n == len(values)
    assert 0 < got.low <= got.high
    assert min(values) <= got.low and got.high <= max(values)
    assert got.low <= got.mean * (1 + 1e-12) and got.mean <= got.high * (1 + 1e-12)


@settings(max_examples=60, deadline=None)
@given(st.lists(fraction, min_size=2, max_size=25))
def test_fraction_interval_stays_in_0_1_and_brackets_the_mean(values: list[float]) -> None:
    got = mean_interval(values, Domain.FRACTION)
    assert 0.0 <= got.low <= got.mean + 1e-12 and got.mean - 1e-12 <= got.high <= 1.0
    assert got.method == "wilson"


def test_the_readme_case_no_longer_crosses_zero() -> None:
    # One diverged seed among tight ones: the shape behind the README's old `101 [-50, 252]` km.
    values = [0.8] * 19 + [2000.0]
    t_half = 2.093 * np.std(values, ddof=1) / math.sqrt(20)
    assert np.mean(values) - t_half < 0  # the Student-t interval would go below zero
    got = mean_interval(values, Domain.POSITIVE)
    assert 0.8 <= got.low < got.mean < got.high <= 2000.0


def test_wilson_matches_the_closed_form_and_the_edges() -> None:
    low, high = wilson(0.5, 20)
    z = 1.959963984540054
    centre, half = (0.5 + z * z / 40) / (1 + z * z / 20), z * math.sqrt(0.25 / 20 + z * z / 1600) / (1 + z * z / 20)
    assert (low, high) == (pytest.approx(centre - half), pytest.approx(centre + half))
    assert wilson(1.0, 20)[1] == 1.0 and wilson(1.0, 20)[0] == pytest.approx(20 / (20 + z * z))
    assert wilson(0.0, 5)[0] == 0.0


def test_intervals_are_reproducible_and_constant_samples_are_points() -> None:
    x = [3.0, 1.0, 4.0, 1.5, 9.0, 2.6]
    assert mean_interval(x, Domain.POSITIVE) == mean_interval(x, Domain.POSITIVE)
    flat = mean_interval([2.0, 2.0, 2.0], Domain.POSITIVE)
    assert (flat.low, flat.high, flat.method) == (2.0, 2.0, "constant")
    one = mean_interval([3.0], Domain.POSITIVE)
    assert one.n == 1 and math.isnan(one.low) and math.isnan(one.std)
    assert mean_interval([], Domain.REAL).n == 0


def test_values_outside_the_domain_are_refused() -> None:
    with pytest.raises(ValueError):
        mean_interval([1.0, -1.0], Domain.POSITIVE)
    with pytest.raises(ValueError):
        mean_interval([0.5, 1.2], Domain.FRACTION)
    with pytest.raises(ValueError):
        mean_interval([1.0, math.inf], Domain.REAL)


def test_paired_difference_uses_the_pairs_not_the_marginals() -> None:
    rng = np.random.default_rng(1)
    shared = rng.lognormal(0.0, 2.0, 15)  # seed-to-seed spread far larger than the policy effect
    a, b = shared * 1.0 + 0.1, shared
    diff = paired_difference(a, b)
    assert diff.low == pytest.approx(0.1) and diff.high == pytest.approx(0.1)  # every pair differs by 0.1
    ratio = paired_ratio(shared * 0.5, shared)
    assert ratio is not None and ratio.mean == pytest.approx(0.5) and ratio.low == pytest.approx(0.5)
    assert paired_ratio([1.0, -1.0], [1.0, 1.0]) is None
    with pytest.raises(ValueError):
        paired_difference([1.0, 2.0], [1.0])


def test_coverage_on_skewed_positive_samples_is_near_nominal() -> None:
    """Monte Carlo: lognormal(0, 1) samples of 20; the true mean exp(1/2) is covered ~95% of the time."""
    rng = np.random.default_rng(7)
    truth = math.exp(0.5)
    hits = []
    for _ in range(150):
        got = mean_interval(rng.lognormal(0.0, 1.0, 20), Domain.POSITIVE)
        hits.append(got.low <= truth <= got.high)
    assert 0.82 <= np.mean(hits) <= 0.99


def test_fraction_coverage_is_at_least_nominal_for_bounded_values() -> None:
    """Wilson over runs is conservative for values in [0, 1] (variance <= p (1 - p))."""
    rng = np.random.default_rng(3)
    hits = []
    for _ in range(300):
        x = rng.beta(8.0, 2.0, 12)
        got = mean_interval(x, Domain.FRACTION)
        hits.append(got.low <= 0.8 <= got.high)
    assert np.mean(hits) >= 0.93
