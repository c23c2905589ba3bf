"""Wall time of each data stage for one profile, run as `dvc repro` runs it (one process per stage).

    python -m benchmarks.stages [--profile default] [--out reports/benchmarks/stages-<profile>.json]

Runs in a temporary directory (params composed from conf/ for the profile), so the repository's
data/ is left alone. Prints a table and writes JSON."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from benchmarks.common import argument_parser, result_file
from benchmarks.scaling import run_stage_process, stage_workspace
from src.core.atomic import write_json

STAGES = ("synthesize", "build_terrain", "build_roughness")


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argument_parser("stages", __doc__)
    parser.add_argument("--profile", default="default")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    out = args.out or result_file(f"stages-{args.profile}")
    records = []
    with stage_workspace([f"profile={args.profile}"]) as (work, params):
        for stage in STAGES:
            ran = run_stage_process(stage, params, work)      # one process per stage, as dvc repro runs them
            records.append({"stage": stage, "profile": args.profile, "seconds": ran["seconds"],
                            "summary": ran["summary"], "cpus": os.cpu_count(), "python": platform.python_version()})
    print(f"{'stage':<16} {'seconds':>8}  summary")
    for record in records:
        print(f"{record['stage']:<16} {record['seconds']:>8.1f}  {record['summary']}")
    write_json(out, records)
    print(f"wrote {out}")
    return records


if __name__ == "__main__":
    main()
