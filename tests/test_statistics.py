"""src/statistics.py: the paired and Welch t-tests against hand-computed values and scipy, Holm's adjustment, the
detectable difference (power 0.8 under the noncentral t), the verdicts and the cases with too few seeds or no spread."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from src.statistics import ALPHA, CONFIDENCE, POWER, Comparison, compare, holm, verdict

T_0975_DF4 = 2.7764451052       # t quantile 0.975 with 4 degrees of freedom
Z_0975, Z_08 = 1.9599639845, 0.8416212336

PREFERRED = {0: 1.0, 1: 2.0, 2: 4.0, 3: 5.0, 4: 3.0}
DIFFERENCES = [0.5, 1.0, 0.2, 0.8, 0.5]          # mean 0.6, squared deviations 0.01 + 0.16 + 0.16 + 0.04 + 0.01 = 0.38
OTHER = {seed: value - d for (seed, value), d in zip(PREFERRED.items(), DIFFERENCES, strict=True)}


def _power(difference: float, error: float, df: float) -> float:
    """The probability that a two-sided t-test at ALPHA rejects at this true difference (noncentral t): P(T > c) +
    P(T < -c), the lower tail written as nct.sf at the negated noncentrality, since nct.cdf(-c, ...) is NaN for
    noncentralities beyond about 7.5 in scipy 1.17 (the one seed pair of n = 2 needs about 16)."""
    critical = stats.t.ppf(1 - ALPHA / 2, df)
    return stats.nct.sf(critical, df, difference / error) + stats.nct.sf(critical, df, -difference / error)


def _shifted(n: int, shift: float, spread: float) -> tuple[dict[int, float], dict[int, float]]:
    """Arms over seeds 0..n-1 whose per-seed differences have mean `shift` and sample sd exactly `spread`."""
    steps = np.arange(n, dtype=float)
    z = (steps - steps.mean()) / steps.std(ddof=1)
    other = {seed: 10.0 + seed for seed in range(n)}
    return {seed: other[seed] + shift + spread * z[seed] for seed in range(n)}, other


def test_paired_matches_the_hand_computation_and_scipy():
    result = compare(PREFERRED, OTHER)
    error = math.sqrt(0.38 / 4 / 5)                  # sd / sqrt(n)
    assert result.test == "paired t" and result.reason == ""
    assert (result.n_preferred, result.n_other) == (5, 5)
    assert result.difference == pytest.approx(0.6)
    assert result.ci_low == pytest.approx(0.6 - T_0975_DF4 * error)
    assert result.ci_high == pytest.approx(0.6 + T_0975_DF4 * error)
    assert 0.6 / error == pytest.approx(4.3528, abs=1e-4)
    scipy_result = stats.ttest_rel(list(PREFERRED.values()), list(OTHER.values()))
    assert scipy_result.statistic == pytest.approx(0.6 / error)
    assert result.p == pytest.approx(scipy_result.pvalue, rel=1e-9)
    assert result.p == pytest.approx(2 * stats.t.sf(0.6 / error, 4), rel=1e-9)


def test_paired_pairs_by_seed_not_by_insertion_order():
    reordered = {seed: OTHER[seed] for seed in reversed(list(OTHER))}
    assert compare(PREFERRED, reordered) == compare(PREFERRED, OTHER)


def test_welch_matches_the_hand_computation_and_scipy():
    preferred = {0: 1.0, 1: 2.0, 2: 3.0, 3: 4.0}                    # mean 2.5, variance 5 / 3
    other = {0: 0.0, 1: 0.5, 2: 1.0, 4: 3.0, 5: 0.5}                # mean 1.0, variance 5.5 / 4
    result = compare(preferred, other)
    v1, v2 = (5 / 3) / 4, (5.5 / 4) / 5
    error = math.sqrt(v1 + v2)
    df = (v1 + v2) ** 2 / (v1**2 / (4 - 1) + v2**2 / (5 - 1))
    assert result.test == "Welch t" and (result.n_preferred, result.n_other) == (4, 5)
    assert result.difference == pytest.approx(1.5)
    half_width = stats.t.ppf(0.975, df) * error
    assert (result.ci_low, result.ci_high) == pytest.approx((1.5 - half_width, 1.5 + half_width))
    scipy_result = stats.ttest_ind(list(preferred.values()), list(other.values()), equal_var=False)
    assert scipy_result.statistic == pytest.approx(1.5 / error)
    assert scipy_result.df == pytest.approx(df)
    assert result.p == pytest.approx(scipy_result.pvalue, rel=1e-9)
    interval = scipy_result.confidence_interval(CONFIDENCE)
    assert (result.ci_low, result.ci_high) == pytest.approx((interval.low, interval.high))
    # the detectable difference uses the Welch df and standard error
    assert _power(result.detectable, error, df) == pytest.approx(POWER, abs=1e-6)


def test_identical_arms_are_null():
    result = compare(PREFERRED, dict(PREFERRED))
    assert result.p == 1.0 and result.difference == 0.0
    assert verdict(result, holm([result.p])[0], higher_is_better=True) == "not decided"


def test_small_symmetric_noise_is_not_decided():
    noise = [0.01, -0.01, 0.02, -0.02, 0.0]
    preferred = {seed: value + e for (seed, value), e in zip(PREFERRED.items(), noise, strict=True)}
    result = compare(preferred, PREFERRED)
    assert result.p > 0.9
    assert result.ci_low < 0 < result.ci_high
    assert verdict(result, result.p, higher_is_better=True) == "not decided"


def test_a_large_shift_is_detected():
    noise = [0.01, -0.01, 0.02, -0.02, 0.0]
    preferred = {seed: value + 3.0 + e for (seed, value), e in zip(PREFERRED.items(), noise, strict=True)}
    result = compare(preferred, PREFERRED)
    assert result.test == "paired t" and result.p < 1e-3
    assert result.ci_low > 0
    assert verdict(result, result.p, higher_is_better=True) == "supports"
    assert verdict(result, result.p, higher_is_better=False) == "contradicts"


def test_unequal_seed_sets_switch_to_welch_and_non_finite_values_are_dropped():
    other = {**OTHER, 2: math.nan}
    result = compare(PREFERRED, other)
    assert result.test == "Welch t" and (result.n_preferred, result.n_other) == (5, 4)
    kept = [value for seed, value in OTHER.items() if seed != 2]
    scipy_result = stats.ttest_ind(list(PREFERRED.values()), kept, equal_var=False)
    assert result.p == pytest.approx(scipy_result.pvalue, rel=1e-9)
    assert compare({**PREFERRED, 5: 2.0}, OTHER).test == "Welch t"
    assert compare({**PREFERRED, 5: math.inf}, OTHER) == compare(PREFERRED, OTHER)


def test_holm_hand_example():
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])


def test_holm_passes_none_through_without_counting_it():
    adjusted = holm([0.01, None, 0.04])
    assert adjusted[1] is None
    assert [adjusted[0], adjusted[2]] == pytest.approx([0.02, 0.04])
    assert holm([None, None]) == [None, None] and holm([]) == []


def test_holm_caps_at_one_and_is_monotone_in_sorted_order():
    assert holm([0.6, 0.7]) == [1.0, 1.0]                               # 0.6*2 = 1.2, 0.7*1 = 0.7
    assert holm([0.9, 0.3, 0.4]) == pytest.approx([0.9, 0.9, 0.9])     # 0.3*3, max(0.4*2, 0.9), max(0.9, 0.9)
    assert holm([0.02]) == [0.02]


def test_holm_rejects_values_that_are_not_p_values():
    with pytest.raises(ValueError, match="p-values"):
        holm([0.01, 1.5])
    with pytest.raises(ValueError, match="p-values"):
        holm([math.nan])


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_detectable_difference_has_power_08(n):
    preferred, other = _shifted(n, shift=0.3, spread=0.5)
    result = compare(preferred, other)
    error = 0.5 / math.sqrt(n)
    assert _power(result.detectable, error, n - 1) == pytest.approx(POWER, abs=1e-6)
    assert result.detectable > (Z_0975 + Z_08) * error          # the normal approximation is too optimistic


def test_detectable_difference_shrinks_as_seeds_grow():
    detectable = [compare(*_shifted(n, shift=0.3, spread=0.5)).detectable for n in (2, 3, 5, 10, 20)]
    assert detectable == sorted(detectable, reverse=True) and len(set(detectable)) == 5


def test_detectable_difference_follows_alpha_and_power():
    baseline = compare(PREFERRED, OTHER).detectable
    assert compare(PREFERRED, OTHER, alpha=0.01).detectable > baseline
    assert compare(PREFERRED, OTHER, power=0.9).detectable > baseline
    with pytest.raises(ValueError, match="alpha"):
        compare(PREFERRED, OTHER, alpha=0.9, power=0.8)


def _comparison(difference: float | None) -> Comparison:
    return Comparison("paired t", 5, 5, difference, None, None, None, None)


@pytest.mark.parametrize(("difference", "higher_is_better", "adjusted_p", "expected"), [
    (0.2, True, 0.01, "supports"),
    (-0.2, True, 0.01, "contradicts"),
    (-0.2, False, 0.01, "supports"),
    (0.2, False, 0.01, "contradicts"),
    (0.2, True, 0.2, "not decided"),
    (-0.2, False, 0.2, "not decided"),
    (0.2, True, ALPHA, "not decided"),           # the threshold is strict
    (0.2, True, None, "not decided"),
    (None, True, 0.01, "not decided"),
])
def test_verdict(difference, higher_is_better, adjusted_p, expected):
    assert verdict(_comparison(difference), adjusted_p, higher_is_better) == expected


def test_one_seed_per_arm_gives_a_difference_but_no_test():
    result = compare({0: 1.0}, {0: 0.25})
    assert result.test == "paired t" and result.difference == 0.75
    assert (result.p, result.ci_low, result.ci_high, result.detectable) == (None, None, None, None)
    assert result.reason == "one seed per setting: no spread"
    assert verdict(result, holm([result.p])[0], higher_is_better=True) == "not decided"


def test_one_seed_in_one_arm_only():
    result = compare({0: 1.0, 1: 3.0, 2: 2.0}, {0: 1.5, 1: math.nan})
    assert result.test == "Welch t" and (result.n_preferred, result.n_other) == (3, 1)
    assert result.difference == pytest.approx(0.5) and result.p is None
    assert result.reason == "one seed for the other setting: no spread"


def test_an_arm_without_values_gives_no_difference():
    result = compare({0: math.nan, 1: math.nan}, {0: 1.0, 1: 2.0})
    assert result.difference is None and result.p is None and result.n_preferred == 0
    assert result.reason == "no finite value for the preferred setting"
    assert compare({}, {}).reason == "no finite value for either setting"


def test_zero_spread_with_a_difference():
    result = compare({seed: seed + 1.0 for seed in range(5)}, {seed: float(seed) for seed in range(5)})
    assert result.test == "paired t" and result.reason == ""
    assert (result.difference, result.ci_low, result.ci_high, result.p, result.detectable) == (1.0, 1.0, 1.0, 0.0, 0.0)
    assert verdict(result, holm([result.p])[0], higher_is_better=False) == "contradicts"


def test_zero_spread_without_a_difference():
    result = compare({0: 2.0, 1: 2.0, 2: 2.0}, {3: 2.0, 4: 2.0})
    assert result.test == "Welch t"
    assert (result.difference, result.ci_low, result.ci_high, result.p, result.detectable) == (0.0, 0.0, 0.0, 1.0, 0.0)


def test_welch_with_one_constant_arm_still_has_a_test():
    result = compare({0: 2.0, 1: 2.0, 2: 2.0}, {3: 1.0, 4: 1.5, 5: 0.5})
    error = math.sqrt(0.25 / 3)                      # only the other arm's spread; Welch's df is then n_other - 1 = 2
    assert result.p == pytest.approx(2 * stats.t.sf(1.0 / error, 2), rel=1e-9)
    assert _power(result.detectable, error, 2) == pytest.approx(POWER, abs=1e-6)
