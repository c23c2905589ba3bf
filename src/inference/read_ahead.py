"""Frames read and decoded ahead, on a thread of their own (thesis Sec. V-B: the robot's camera
delivers frames while the network works on the last one): decoding frame k+1 overlaps the network's
work on frame k, so a frame costs the path only the part of its reading that did not overlap.

OpenCV's decoder and torch's kernels release the GIL, so the two run in parallel. Errors keep their
place: a frame that fails to read raises in the consumer, after every frame before it."""

from __future__ import annotations

import dataclasses
import queue
import threading
import time
from collections.abc import Iterable, Iterator

from src.inference.sources import Frame

DEPTH = 2                      # frames decoded ahead: one in hand, one in the queue
_POLL_S = 0.05                 # how often a blocked reader checks whether the consumer has stopped
_END = object()


def read_ahead(frames: Iterable[Frame], depth: int = DEPTH) -> Iterator[Frame]:
    """`frames`, each with `wait_ms` set: how long the consumer waited for it (its read time when the
    reader fell behind, near zero when the frame was decoded in time). Closing the iterator early
    stops the reader thread and closes `frames`."""
    if depth < 1:
        raise ValueError(f"depth must be >= 1, got {depth}")
    ready: queue.Queue = queue.Queue(maxsize=depth)
    stopped = threading.Event()

    def offer(item: object) -> bool:
        while not stopped.is_set():
            try:
                ready.put(item, timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def reader() -> None:
        source = iter(frames)
        try:
            for frame in source:
                if not offer(frame):
                    return
            offer(_END)
        except BaseException as error:  # handed to the consumer, raised there in order
            offer(error)
        finally:
            close = getattr(source, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=reader, name="tsre-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            started = time.perf_counter()
            item = ready.get()
            waited_ms = (time.perf_counter() - started) * 1e3
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield dataclasses.replace(item, wait_ms=waited_ms)
    finally:
        stopped.set()
        thread.join()
