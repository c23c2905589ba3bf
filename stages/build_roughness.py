"""Stage build_roughness: GeoMat patches -> data/roughness (ground truth of App. D.2, in cm), on every
core ($TSRE_WORKERS to set how many; the bytes are the same for any number)."""

from __future__ import annotations

from src.core import paths
from src.core.atomic import atomic_directory, write_json
from src.core.config import Params
from src.core.stage import run_stage
from src.data.build_roughness import build_roughness_dataset
from src.data.parallel import worker_count


def build_roughness(params: Params) -> None:
    output = paths.ROUGHNESS
    with atomic_directory(output) as staging:
        stats = build_roughness_dataset(params.data.geomat_root, params.roughness, staging, worker_count())
        write_json(staging / "stats.json", stats)
    train, val = stats["splits"]["train"], stats["splits"]["val"]
    print(f"build_roughness: wrote {output}/train ({train['patches']} patches), {output}/val "
          f"({val['patches']} patches), {output}/stats.json; roughness {train['min_cm']:.2f}-"
          f"{train['max_cm']:.2f} cm (train); skipped {stats['skipped']['total']}")


if __name__ == "__main__":
    run_stage("build_roughness", build_roughness)
