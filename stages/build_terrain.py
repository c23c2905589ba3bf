"""Stage build_terrain: raw ADE20K + OpenSurfaces -> data/terrain (labels of Table D.1)."""

from __future__ import annotations

from pathlib import Path

from src.atomic import atomic_directory, write_json
from src.data.terrain_dataset import build_terrain_dataset
from src.params import require
from src.stage import run_stage

OUTPUT = Path("data/terrain")


def build_terrain(params: dict) -> None:
    data = {key: require(params, f"data.{key}") for key in ("ade20k_root", "ade20k_layout", "opensurfaces_root")}
    with atomic_directory(OUTPUT) as staging:
        stats = build_terrain_dataset(data, params["terrain"], int(params["seed"]), staging)
        write_json(staging / "stats.json", stats)
    images, skipped = stats["images"], stats["skipped"]
    print(f"build_terrain: wrote {OUTPUT}/train ({images['train']} images), {OUTPUT}/val "
          f"({images['val']} images), {OUTPUT}/stats.json; skipped {skipped['total']} "
          f"{skipped['by_reason'] or ''}".rstrip())


if __name__ == "__main__":
    run_stage("build_terrain", build_terrain)
