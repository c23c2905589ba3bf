"""Stage headline: the study's headline numbers -> metrics/headline.json (src/report/headline.py)."""

from __future__ import annotations

from pathlib import Path

from src.core import outputs, paths
from src.core.config import Params
from src.core.stage import run_stage
from src.report.headline import Headline, headline


def stage(params: Params) -> None:
    numbers = headline(Path.cwd(), params)
    outputs.write_output(paths.HEADLINE, Headline, numbers)
    print(f"headline: wrote {paths.HEADLINE} (dvc metrics show)")


if __name__ == "__main__":
    run_stage("headline", stage)
