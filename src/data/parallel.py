"""Both cores for a loop over independent items (decoding and resizing photos, a patch's ground
truth). Worker processes return each item's result in the items' order, so what the caller writes
from them is what its serial loop writes, byte for byte (tests/data/test_parallel.py).

The workers are started with `spawn`: OpenCV's thread pool does not survive `fork`
(opencv/opencv#5150). So the function must pickle: a module-level function, or a
functools.partial of one with picklable arguments. A worker's start costs its imports (a second or
two), so the workers stay up for the process's next map, until it exits."""

from __future__ import annotations

import atexit
import functools
import multiprocessing
import multiprocessing.pool
import os
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

from src.core.errors import DataError

WORKERS_VARIABLE = "TSRE_WORKERS"     # TSRE_WORKERS=1: the serial loop, in this process
Item = TypeVar("Item")
Result = TypeVar("Result")


def worker_count() -> int:
    """$TSRE_WORKERS, or else the number of cores this process may run on."""
    value = os.environ.get(WORKERS_VARIABLE, "")
    if not value:
        return len(os.sched_getaffinity(0))
    if not value.isdigit() or int(value) < 1:
        raise DataError(WORKERS_VARIABLE, f"must be a whole number of workers, at least 1, not {value!r}")
    return int(value)


def ordered_map(function: Callable[[Item], Result], items: Sequence[Item], workers: int
                ) -> Iterator[Result | DataError]:
    """function(item) for each item, in the items' order, on `workers` processes (1: in this one).
    A DataError that `function` raises for an item is that item's result, so that the caller skips or
    raises it as its serial loop would; any other exception stops the map."""
    if workers <= 1 or len(items) < 2:
        yield from map(functools.partial(_returning_data_errors, function), items)
        return
    chunk = max(1, min(16, len(items) // (4 * workers)))
    pool = _pool(workers)
    finished = False
    try:
        for result in pool.imap(functools.partial(_returning_data_errors, function, portable=True), items, chunk):
            yield DataError(*result.fields) if isinstance(result, _FailedItem) else result
        finished = True
    finally:
        if not finished:      # the caller stopped early (an error): its remaining items must not run on
            _POOLS.pop(workers).terminate()


_POOLS: dict[int, multiprocessing.pool.Pool] = {}


def _pool(workers: int) -> multiprocessing.pool.Pool:
    """The process's pool of `workers` workers, started on first use and stopped when the process exits."""
    if not _POOLS:
        atexit.register(stop_workers)
    if workers not in _POOLS:
        _POOLS[workers] = multiprocessing.get_context("spawn").Pool(workers, initializer=_one_thread_each)
    return _POOLS[workers]


def stop_workers() -> None:
    """Stop the process's workers and wait for them (benchmarks.scaling then reads their peak memory)."""
    while _POOLS:
        pool = _POOLS.popitem()[1]
        pool.close()
        pool.join()


class _FailedItem:
    """A DataError on its way back from a worker (its own arguments do not survive pickling)."""

    def __init__(self, error: DataError):
        self.fields = (error.path, error.problem, error.reason)


def _returning_data_errors(function: Callable, item, portable: bool = False):
    try:
        return function(item)
    except DataError as error:
        return _FailedItem(error) if portable else error


def _one_thread_each() -> None:
    """A worker leaves the other cores to the other workers: OpenCV runs on its own thread."""
    import cv2

    cv2.setNumThreads(1)
