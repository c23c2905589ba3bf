"""The report stage's library: reads what the stages wrote, sets every table of the study
beside the thesis's values, redraws its figures, and renders one self-contained HTML page.

`build_report` is imported when it is asked for, so that `python -m src.report.reference` runs
without loading the rest of the report (and its figures' libraries) first."""

from __future__ import annotations

__all__ = ["build_report"]


def __getattr__(name: str) -> object:
    if name == "build_report":
        from src.report.render import build_report

        return build_report
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
