"""Progress in a log (src/core/progress.py): the items pass through unchanged, a line every interval
and one at the end; a loop shorter than the interval prints nothing."""

from __future__ import annotations

import itertools

from src.core import progress as progress_module
from src.core.progress import progress


def test_a_log_gets_a_line_per_interval_and_one_at_the_end(monkeypatch, capsys):
    ticks = itertools.count(0.0, 4.0)         # every item takes 4 s
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: next(ticks))
    assert list(progress(range(6), "build", total=6, every_s=10.0)) == list(range(6))
    assert capsys.readouterr().err.split("\n") == [
        "build: 3/6 items, 0.2/s",       # 12 s after the start
        "build: 6/6 items, 0.2/s",       # 12 s after the last line
        "build: 6/6 items in 28 s", ""]


def test_a_short_loop_prints_nothing(capsys):
    assert list(progress(iter("abc"), "quick", total=3)) == ["a", "b", "c"]
    assert capsys.readouterr().err == ""
