"""Stage build_roughness: GeoMat patches -> data/roughness (ground truth of App. D.2, in cm)."""

from __future__ import annotations

from pathlib import Path

from src.atomic import atomic_directory, write_json
from src.data.roughness_dataset import build_roughness_dataset
from src.params import require
from src.stage import run_stage

OUTPUT = Path("data/roughness")


def build_roughness(params: dict) -> None:
    with atomic_directory(OUTPUT) as staging:
        stats = build_roughness_dataset(require(params, "data.geomat_root"), params["roughness"], staging)
        write_json(staging / "stats.json", stats)
    train, val = stats["splits"]["train"], stats["splits"]["val"]
    print(f"build_roughness: wrote {OUTPUT}/train ({train['patches']} patches), {OUTPUT}/val "
          f"({val['patches']} patches), {OUTPUT}/stats.json; roughness {train['min_cm']:.2f}-"
          f"{train['max_cm']:.2f} cm (train); skipped {stats['skipped']['total']}")


if __name__ == "__main__":
    run_stage("build_roughness", build_roughness)
