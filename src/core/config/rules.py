"""The range rules the sections' `__post_init__` share; each raises a ConfigError naming the field
(as_settings adds the section's path in params.yaml)."""

from __future__ import annotations

import math

from src.core.errors import ConfigError


def choice(key: str, value: object, allowed: tuple) -> None:
    if value not in allowed:
        raise ConfigError(key, f"'{value}' must be one of {', '.join(map(str, allowed))}")


def within(key: str, value: float, low: float, high: float, *, open_low: bool = False,
           open_high: bool = False) -> None:
    """`value` in [low, high] (or open at either end); NaN and infinity are always outside."""
    if not math.isfinite(value):
        raise ConfigError(key, f"{value} must be a finite number")
    above = value > low if open_low else value >= low
    below = value < high if open_high else value <= high
    if not (above and below):
        if high == math.inf:
            raise ConfigError(key, f"{value} must be {'>' if open_low else '>='} {low}")
        left, right = "(" if open_low else "[", ")" if open_high else "]"
        raise ConfigError(key, f"{value} must be within {left}{low}, {high}{right}")


# Upper bounds of the settings that size an allocation or a loop: far above any real run, low enough
# that a typo (an extra digit, a wrong unit) is refused instead of allocating terabytes or looping for years.
MAX_SEED = 2**31 - 1            # every seeded library takes it (OpenCV's and NumPy's legacy seeds are 32-bit)
MAX_EPOCHS = 10_000
MAX_BATCH = 4096
MAX_ITEMS = 10_000_000          # images, photos or patches a stage makes or selects
MAX_SIDE = 16_384               # pixels: an image's, a frame's or a patch's side
MAX_NEIGHBOURS = 1_000          # points of a plane fit (the study: 9)
MAX_REPEATS = 100_000           # seeds, benchmark runs, frames, bins, samples
MAX_THREADS = 1_024


def count(key: str, value: int, low: int, high: int) -> None:
    """A whole number within [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(key, f"{value} must be a whole number within {low}..{high}")


def at_least(key: str, value: float, low: float) -> None:
    if not math.isfinite(value) or not value >= low:
        raise ConfigError(key, f"{value} must be >= {low}")


def pair(key: str, values: list, low: float = 1, high: float = MAX_SIDE) -> None:
    """A [first, second] pair (height and width, or a range) of values within [low, high]."""
    if len(values) != 2 or not all(low <= value <= high for value in values):
        raise ConfigError(key, f"{list(values)} must be two values within {low}..{high}")


def positive_range(key: str, values: list[float]) -> None:
    """A [low, high] range of finite numbers with 0 < low <= high."""
    if len(values) != 2 or not all(math.isfinite(v) for v in values) or not 0 < values[0] <= values[1]:
        raise ConfigError(key, f"must be [low, high] with 0 < low <= high, got {list(values)}")


def positive(key: str, value: float) -> None:
    within(key, value, 0.0, math.inf, open_low=True)
