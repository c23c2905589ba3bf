"""Frames read ahead on a thread of their own: the same frames in the same order, each with the time
the consumer waited, errors raised in their place, and the reader stopped when the consumer stops."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from src.core.errors import DataError
from src.inference.read_ahead import read_ahead
from src.inference.sources import Frame


def frames(count: int, read_s: float = 0.0, fail_at: int | None = None, closed: list | None = None):
    try:
        for index in range(count):
            if index == fail_at:
                raise DataError(f"frame{index}.png", "corrupt image")
            time.sleep(read_s)
            yield Frame(index, f"frame{index}.png", np.full((2, 2, 3), index, np.uint8), read_s * 1e3)
    finally:
        if closed is not None:
            closed.append(True)


def test_the_frames_come_in_order_with_their_wait():
    seen = list(read_ahead(frames(5)))
    assert [frame.index for frame in seen] == list(range(5))
    assert [int(frame.image[0, 0, 0]) for frame in seen] == list(range(5))
    assert all(frame.wait_ms is not None and frame.wait_ms >= 0 for frame in seen)


def test_reading_overlaps_the_consumers_work():
    """Each frame takes 20 ms to read and 20 ms to use: read ahead, the consumer waits only for the first."""
    waits = []
    for frame in read_ahead(frames(6, read_s=0.02)):
        waits.append(frame.wait_ms)
        time.sleep(0.03)
    assert waits[0] >= 15 and max(waits[2:]) < 10


def test_an_error_is_raised_after_the_frames_before_it():
    seen = []
    with pytest.raises(DataError, match="frame3.png: corrupt image"):
        for frame in read_ahead(frames(6, fail_at=3)):
            seen.append(frame.index)
    assert seen == [0, 1, 2]


def test_stopping_early_stops_the_reader_and_closes_the_source():
    closed: list = []
    before = threading.active_count()
    stream = read_ahead(frames(1000, closed=closed))
    assert next(stream).index == 0
    stream.close()
    assert closed == [True] and threading.active_count() == before
    with pytest.raises(ValueError, match="depth"):
        next(read_ahead(frames(1), depth=0))
