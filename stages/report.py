"""Stage report: metrics/, evaluation/, models/*/history.tsv, data/terrain/stats.json, sweeps
-> reports/index.html (one self-contained page: every thesis table beside ours)."""

from __future__ import annotations

from pathlib import Path

from src.atomic import write_text
from src.report import build_report
from src.stage import run_stage

PARAMS = Path("params.yaml")
REPORT = Path("reports/index.html")


def stage(params: dict) -> None:
    html = build_report(Path("."), params, PARAMS, report=REPORT.as_posix())   # all of it, before any write
    write_text(REPORT, html)
    print(f"report: wrote {REPORT} ({len(html.encode('utf-8')) / 1e6:.1f} MB)")


if __name__ == "__main__":
    run_stage("report", stage, str(PARAMS))
