"""Progress of a long loop that reads well where it is shown: tqdm's bar on a terminal, and in a log
(`dvc repro`'s output, CI) one line every `every_s` seconds and one at the end, never a bar redrawn
with carriage returns."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

Item = TypeVar("Item")


def progress(items: Iterable[Item], label: str, total: int, every_s: float = 10.0) -> Iterator[Item]:
    """`items`, passed through, while their progress is shown on stderr (`label: 120/4000 items, 35/s`)."""
    if sys.stderr.isatty():
        yield from tqdm(items, desc=label, total=total, leave=False)
        return
    start = last = time.monotonic()
    done = 0
    for item in items:
        yield item
        done += 1
        now = time.monotonic()
        if now - last >= every_s:
            last = now
            print(f"{label}: {done}/{total} items, {done / (now - start):.1f}/s", file=sys.stderr, flush=True)
    if last > start:      # a line was printed: say that the loop finished
        print(f"{label}: {done}/{total} items in {time.monotonic() - start:.0f} s", file=sys.stderr, flush=True)
