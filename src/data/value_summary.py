"""The summary of a split's roughness values in data/roughness/stats.json (count, min, max, mean,
percentiles, histogram), gathered one patch at a time, so that memory stays flat however many
patches a release has.

The percentiles are numpy's default (`np.percentile`, linear), exactly, without holding the values:
a value's float32 bits, made order-preserving, are counted by their high 16 bits as patches arrive;
a second pass over the written patches counts the low 16 bits inside the few bins that hold the
ranks wanted. A rank's value is then known to the last bit (tests/data/test_value_summary.py)."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

BINS = 1 << 16          # 16 bits a level
SIGN = np.uint32(0x80000000)


def order_keys(values: np.ndarray) -> np.ndarray:
    """float32 values -> uint32 keys in the same order (positives above negatives, each in order)."""
    bits = np.ascontiguousarray(values, np.float32).view(np.uint32)
    return np.where(bits & SIGN, ~bits, bits | SIGN)


def key_value(key: int) -> np.float32:
    bits = key ^ 0x80000000 if key & 0x80000000 else ~key & 0xFFFFFFFF
    return np.array([bits], np.uint32).view(np.float32)[0]


class ValueSummary:
    """Add each patch's valid values with `add`; then `summary(reread)`, where `reread()` yields the
    same values again, patch by patch."""

    def __init__(self, histogram_edges: np.ndarray):
        self.edges = histogram_edges
        self.count = 0
        self.total = 0.0                       # float64: the mean does not depend on the order of the sum
        self.minimum = np.float32(np.inf)
        self.maximum = np.float32(-np.inf)
        self.histogram = np.zeros(len(histogram_edges) - 1, np.int64)
        self.above_max = 0
        self.high_counts = np.zeros(BINS, np.int64)

    def add(self, values: np.ndarray) -> None:
        if not values.size:
            return
        self.count += int(values.size)
        self.total += float(values.sum(dtype=np.float64))
        self.minimum = min(self.minimum, values.min())
        self.maximum = max(self.maximum, values.max())
        self.histogram += np.histogram(values, bins=self.edges)[0]
        self.above_max += int((values > self.edges[-1]).sum())
        self.high_counts += np.bincount(order_keys(values) >> 16, minlength=BINS)

    def percentiles(self, quantiles: Iterable[int], reread: Callable[[], Iterable[np.ndarray]]) -> dict[str, float]:
        """np.percentile(all values, q) for each q, from one more pass over the values."""
        wanted = {q: _neighbours(self.count, q) for q in quantiles}
        ranks = sorted({rank for previous, following, _ in wanted.values() for rank in (previous, following)})
        high_ends = np.cumsum(self.high_counts)
        bins = {rank: int(np.searchsorted(high_ends, rank, side="right")) for rank in ranks}
        low_counts = {high: np.zeros(BINS, np.int64) for high in set(bins.values())}
        for values in reread():
            keys = order_keys(values)
            for high, counts in low_counts.items():
                counts += np.bincount(keys[(keys >> 16) == high] & 0xFFFF, minlength=BINS)
        order_statistic = {}
        for rank, high in bins.items():
            below = int(high_ends[high - 1]) if high else 0
            low = int(np.searchsorted(np.cumsum(low_counts[high]), rank - below, side="right"))
            order_statistic[rank] = key_value((high << 16) | low)
        # numpy's own interpolation between the two neighbours, at numpy's own weight
        return {str(q): float(np.quantile(np.array([order_statistic[previous], order_statistic[following]],
                                                   np.float32), weight))
                for q, (previous, following, weight) in wanted.items()}

    def summary(self, reread: Callable[[], Iterable[np.ndarray]]) -> dict:
        return {"valid_pixels": self.count, "min_cm": float(self.minimum), "max_cm": float(self.maximum),
                "mean_cm": self.total / self.count,
                "percentiles_cm": self.percentiles((1, 50, 99), reread),
                "histogram": {"edges_cm": self.edges.round(6).tolist(), "counts": self.histogram.tolist(),
                              "above_max": self.above_max}}


def _neighbours(count: int, q: int) -> tuple[int, int, float]:
    """The ranks np.percentile interpolates between for `q` of `count` values, and its weight."""
    virtual = (count - 1) * np.true_divide(q, 100)
    if virtual >= count - 1:
        return count - 1, count - 1, 0.0
    previous = int(np.floor(virtual))
    return previous, previous + 1, float(virtual - previous)
