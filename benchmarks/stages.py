"""Wall time of each data stage for one profile, run as `dvc repro` runs it (one process per stage).

    python benchmarks/stages.py [--profile default] [--out reports/benchmarks/stages-<profile>.json]

Runs in a temporary directory (params composed from conf/ for the profile), so the repository's
data/ is left alone. Prints a table and writes JSON."""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))

from src.atomic import write_json  # noqa: E402
from src.params import compose_params  # noqa: E402

STAGES = ("synthesize", "build_terrain", "build_roughness")


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="default")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    out = args.out or REPOSITORY / "reports" / "benchmarks" / f"stages-{args.profile}.json"
    records = []
    with tempfile.TemporaryDirectory(prefix="tsre-stages-") as work:
        work = Path(work)
        (work / "params.yaml").write_text(compose_params([f"profile={args.profile}"]), encoding="utf-8")
        (work / "conf").symlink_to(REPOSITORY / "conf")
        environment = {**os.environ, "PYTHONPATH": str(REPOSITORY)}
        for stage in STAGES:
            started = time.perf_counter()
            result = subprocess.run([sys.executable, "-m", f"stages.{stage}"], cwd=work, env=environment,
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
