"""Stage build_terrain: raw ADE20K + OpenSurfaces -> data/terrain (labels of Table D.1), on every core
($TSRE_WORKERS to set how many; the bytes are the same for any number)."""

from __future__ import annotations

from src.core import paths
from src.core.atomic import atomic_directory
from src.core.config import Params
from src.core.outputs import TerrainStats, write_output
from src.core.stage import run_stage
from src.data.build_terrain import build_terrain_dataset
from src.data.parallel import worker_count


def build_terrain(params: Params) -> None:
    output = paths.TERRAIN
    with atomic_directory(output) as staging:
        stats = build_terrain_dataset(params.data, params.terrain, params.seed, staging, worker_count())
        write_output(staging / "stats.json", TerrainStats, stats)
    images, skipped = stats["images"], stats["skipped"]
    print(f"build_terrain: wrote {output}/train ({images['train']} images), {output}/val "
          f"({images['val']} images), {output}/stats.json; skipped {skipped['total']} "
          f"{skipped['by_reason'] or ''}".rstrip())


if __name__ == "__main__":
    run_stage("build_terrain", build_terrain)
