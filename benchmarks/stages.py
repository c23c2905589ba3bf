"""Wall time of each data stage for one profile, run as `dvc repro` runs it (one process per stage).

    python -m benchmarks.stages [--profile default] [--out reports/benchmarks/stages-<profile>.json]

Runs in a temporary directory (params composed from conf/ for the profile), so the repository's
data/ is left alone. Prints a table and writes JSON."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import REPOSITORY, argument_parser, result_file
from src.core.atomic import write_json
from src.params import compose_params

STAGES = ("synthesize", "build_terrain", "build_roughness")
# What `python -m stages.<stage>` runs, but with the working folder's params.yaml (run_stage's default
# is the repository's): one process per stage, as dvc repro runs them.
STAGE_COMMAND = ("from pathlib import Path; from src.core.stage import run_stage; from stages.{0} import {0}; "
                 "run_stage('{0}', {0}, Path('params.yaml'))")


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argument_parser("stages", __doc__)
    parser.add_argument("--profile", default="default")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    out = args.out or result_file(f"stages-{args.profile}")
    records = []
    with tempfile.TemporaryDirectory(prefix="tsre-stages-") as work:
        work = Path(work)
        (work / "params.yaml").write_text(compose_params([f"profile={args.profile}"]), encoding="utf-8")
        (work / "conf").symlink_to(REPOSITORY / "conf")
        environment = {**os.environ, "PYTHONPATH": str(REPOSITORY)}
        for stage in STAGES:
            started = time.perf_counter()
            result = subprocess.run([sys.executable, "-c", STAGE_COMMAND.format(stage)], cwd=work, env=environment,
                                    capture_output=True, text=True, check=False)
            seconds = time.perf_counter() - started
            if result.returncode != 0:
                raise SystemExit(f"{stage} failed:\n{result.stderr}")
            summary = next(line for line in result.stdout.splitlines() if line.startswith(f"{stage}: wrote"))
            records.append({"stage": stage, "profile": args.profile, "seconds": round(seconds, 2),
                            "summary": summary, "cpus": os.cpu_count(), "python": platform.python_version()})
    print(f"{'stage':<16} {'seconds':>8}  summary")
    for record in records:
        print(f"{record['stage']:<16} {record['seconds']:>8.1f}  {record['summary']}")
    write_json(out, records)
    print(f"wrote {out}")
    return records


if __name__ == "__main__":
    main()
