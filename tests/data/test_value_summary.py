"""The roughness values' summary from one patch at a time (src/data/value_summary.py) against numpy
on all the values at once: the same percentiles to the last bit, histogram, minimum and maximum."""

from __future__ import annotations

import numpy as np
import pytest

from src.data.value_summary import ValueSummary, key_value, order_keys

EDGES = np.linspace(0.0, 2.0, 21)


def patches(seed: int) -> list[np.ndarray]:
    """A few patches' values: skewed, with ties (rounded), exact zeros, values above the histogram."""
    rng = np.random.default_rng(seed)
    chunks = []
    for _ in range(rng.integers(1, 6)):
        size = int(rng.integers(1, 2000))
        values = [rng.gamma(0.5, 0.4, size), np.round(rng.random(size) * 3, 2),
                  np.where(rng.random(size) < 0.5, 0.0, rng.exponential(1.0, size))][seed % 3]
        chunks.append(values.astype(np.float32))
    return chunks


@pytest.mark.parametrize("seed", range(30))
def test_the_summary_is_numpys_on_all_values(seed):
    chunks = patches(seed)
    summary = ValueSummary(EDGES)
    for chunk in chunks:
        summary.add(chunk)
    values = np.concatenate(chunks)
    quantiles = (0, 1, 37, 50, 99, 100)
    assert summary.percentiles(quantiles, lambda: iter(chunks)) == {
        str(q): float(np.percentile(values, q)) for q in quantiles}
    result = summary.summary(lambda: iter(chunks))
    assert result["histogram"]["counts"] == np.histogram(values, bins=EDGES)[0].tolist()
    assert result["histogram"]["above_max"] == int((values > EDGES[-1]).sum())
    assert (result["valid_pixels"], result["min_cm"], result["max_cm"]) == (
        values.size, float(values.min()), float(values.max()))
    assert result["mean_cm"] == pytest.approx(float(values.astype(np.float64).mean()), rel=1e-12)


def test_the_keys_keep_the_order_of_the_values_and_give_them_back():
    values = np.array([-3.5, -1e-30, -0.0, 0.0, 1e-38, 0.25, 7.0, np.float32(3.4e38)], np.float32)
    keys = order_keys(values)
    assert np.all(np.diff(keys.astype(np.int64)) > 0)
    assert [key_value(int(key)) for key in keys] == list(values)
