"""Stage report: metrics/, evaluation/, models/*/history.tsv, data/terrain/stats.json, sweeps, and
reports/reference.json with the data folders' digests (this run against the committed one)
-> reports/index.html (one self-contained page: every thesis table beside ours)."""

from __future__ import annotations

from pathlib import Path

from src.core import paths
from src.core.atomic import write_text
from src.core.config import PARAMS_FILE, Params
from src.core.stage import run_stage
from src.report import build_report


def stage(params: Params) -> None:
    html = build_report(Path("."), params, PARAMS_FILE, report=paths.REPORT.as_posix())   # all of it, then write
    write_text(paths.REPORT, html)
    print(f"report: wrote {paths.REPORT} ({len(html.encode('utf-8')) / 1e6:.1f} MB)")


if __name__ == "__main__":
    run_stage("report", stage)
