"""The statistics behind the report's verdict on each claim: two settings ("arms"), each a mapping seed -> metric.
Non-finite values are dropped. Arms with the same seeds (at least 2) get a paired t-test on the per-seed
differences; otherwise, with at least 2 values per arm, Welch's t-test. Each comparison gives the difference
(preferred - other), its 95 % t interval, the two-sided p and the smallest true difference these seeds detect
with probability POWER at ALPHA (noncentral t). The p-values of all claims of one report are Holm-adjusted; a
claim is supported (or contradicted) when its adjusted p < ALPHA and the difference points the claimed way (or
the other way), else not decided. Zero spread: a difference of 0 gets p = 1, any other p = 0."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

ALPHA = 0.05
POWER = 0.8
CONFIDENCE = 0.95

PAIRED = "paired t"
WELCH = "Welch t"


SEED = "seed"


def same_value(value: object, wanted: object) -> bool:
    """An override value equal to a reference value, as numbers where both are (1e-3 == 0.001)."""
    try:
        return math.isclose(float(value), float(wanted), rel_tol=1e-12)
    except (TypeError, ValueError):
        return str(value).lower() == str(wanted).lower()


def mean_and_std(values: list[float]) -> tuple[float | None, float | None]:
    """The mean and the sample standard deviation (n - 1); no std for one value, nothing for none."""
    if not values:
        return None, None
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, None
    return mean, math.sqrt(sum((value - mean) ** 2 for value in values) / (len(values) - 1))


def seed_values(rows: list, metric: str) -> dict[int, float]:
    """seed -> the finite value of `metric` in each finished job's row (the row's position where the
    sweep does not set seeds, so that nothing pairs)."""
    import pandas as pd

    values = {}
    for position, row in enumerate(rows):
        value = row[metric]
        if pd.notna(value) and math.isfinite(float(value)):
            values[int(row[SEED]) if SEED in row and pd.notna(row[SEED]) else -1 - position] = float(value)
    return values


@dataclass(frozen=True)
class Comparison:
    """Preferred arm vs other arm. None where undefined; `reason` says why ("" when everything was computed)."""

    test: str                        # PAIRED or WELCH
    n_preferred: int                 # finite values in each arm
    n_other: int
    difference: float | None         # mean per-seed difference (paired), difference of the means (Welch)
    ci_low: float | None             # two-sided CONFIDENCE t interval of the difference
    ci_high: float | None
    p: float | None                  # two-sided
    detectable: float | None         # smallest |true difference| detected with probability `power` at `alpha`
    reason: str = ""


def compare(preferred: Mapping[int, float], other: Mapping[int, float], alpha: float = ALPHA,
            power: float = POWER) -> Comparison:
    """The t-test of `preferred` against `other` (seed -> value), paired when both have the same seeds."""
    from scipy import stats  # loaded when a comparison is made, not when a sweep job starts (it is slow to load)
    if not 0 < alpha < power < 1:
        raise ValueError(f"need 0 < alpha < power < 1, got alpha={alpha}, power={power}")
    first, second = _finite(preferred), _finite(other)
    n1, n2 = len(first), len(second)
    paired = first.keys() == second.keys()
    test = PAIRED if paired else WELCH
    if min(n1, n2) < 2:
        difference = _mean(first.values()) - _mean(second.values()) if n1 and n2 else None
        return Comparison(test, n1, n2, difference, None, None, None, None, _too_few(n1, n2))
    if paired:
        differences = np.array([first[seed] - second[seed] for seed in sorted(first)])
        difference, df = float(differences.mean()), n1 - 1
        error = float(differences.std(ddof=1)) / math.sqrt(n1)
    else:
        a, b = np.array(list(first.values())), np.array(list(second.values()))
        difference = float(a.mean() - b.mean())
        v1, v2 = float(a.var(ddof=1)) / n1, float(b.var(ddof=1)) / n2    # squared standard errors of the means
        error = math.sqrt(v1 + v2)
        # Welch-Satterthwaite; undefined (0 / 0) at zero spread, which is answered below without a df
        df = (v1 + v2) ** 2 / (v1**2 / (n1 - 1) + v2**2 / (n2 - 1)) if error > 0 else math.nan
    if error == 0:
        return Comparison(test, n1, n2, difference, difference, difference, 1.0 if difference == 0 else 0.0, 0.0)
    half_width = float(stats.t.ppf((1 + CONFIDENCE) / 2, df)) * error
    p = float(2 * stats.t.sf(abs(difference) / error, df))
    return Comparison(test, n1, n2, difference, difference - half_width, difference + half_width, p,
                      _detectable(error, df, alpha, power))


def holm(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm-Bonferroni adjusted p-values in the input order; None passes through and is not counted."""
    if any(p is not None and not 0 <= p <= 1 for p in p_values):
        raise ValueError(f"p-values must lie in [0, 1]: {list(p_values)}")
    present = sorted((p, i) for i, p in enumerate(p_values) if p is not None)
    adjusted: list[float | None] = [None] * len(p_values)
    running = 0.0
    for rank, (p, i) in enumerate(present):
        running = max(running, min(1.0, (len(present) - rank) * p))
        adjusted[i] = running
    return adjusted


def verdict(comparison: Comparison, adjusted_p: float | None, higher_is_better: bool, alpha: float = ALPHA) -> str:
    """One of "supports", "contradicts", "not decided": the claim is that the preferred arm is the better one."""
    difference = comparison.difference
    if adjusted_p is None or difference is None or difference == 0 or not adjusted_p < alpha:
        return "not decided"
    return "supports" if (difference > 0) == higher_is_better else "contradicts"


def _detectable(error: float, df: float, alpha: float, power: float) -> float:
    """The true difference at which a two-sided t-test at `alpha` with this standard error and df rejects with
    probability `power`: t = estimate / error follows the noncentral t with noncentrality difference / error."""
    from scipy import optimize, stats
    critical = float(stats.t.ppf(1 - alpha / 2, df))

    def shortfall(shift: float) -> float:
        # P(T > c) + P(T < -c); the lower tail as sf at -shift (by symmetry): scipy's nct.cdf(-c, df, shift)
        # returns NaN for shifts beyond about 7.5 (scipy 1.17)
        return float(stats.nct.sf(critical, df, shift) + stats.nct.sf(critical, df, -shift)) - power

    high = 1.0    # shortfall(0) = alpha - power < 0; double until the root is bracketed
    while shortfall(high) < 0:
        high *= 2
    return float(optimize.brentq(shortfall, 0.0, high)) * error


def _finite(values: Mapping[int, float]) -> dict[int, float]:
    return {seed: float(value) for seed, value in values.items() if math.isfinite(value)}


def _mean(values: Iterable[float]) -> float:
    return float(np.mean(list(values)))


def _too_few(n1: int, n2: int) -> str:
    """Why an arm with fewer than 2 finite values leaves p, the interval and the detectable difference undefined."""
    if n1 == 0 or n2 == 0:
        arm = "either setting" if n1 == n2 == 0 else "the preferred setting" if n1 == 0 else "the other setting"
        return f"no finite value for {arm}"
    if n1 == n2 == 1:
        return "one seed per setting: no spread"
    return f"one seed for the {'preferred' if n1 == 1 else 'other'} setting: no spread"
