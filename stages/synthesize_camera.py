"""Stage synthesize_camera: the embedded default's held-out camera split (src/data/synthetic/camera_writer.py),
on every core ($TSRE_WORKERS to set how many; the bytes are the same for any number)."""

from __future__ import annotations

from src.core import paths
from src.core.atomic import atomic_directory
from src.core.config import Params
from src.core.stage import run_stage
from src.data.parallel import worker_count
from src.data.synthetic.camera_writer import write_camera_split


def synthesize_camera(params: Params) -> None:
    with atomic_directory(paths.CAMERA) as staging:
        written = write_camera_split(staging, params.camera_split, params.seed, worker_count())
    print(f"synthesize_camera: wrote {paths.CAMERA} ({written['images']} photos, "
          f"{written['labelled_pixels']} labelled pixels)")


if __name__ == "__main__":
    run_stage("synthesize_camera", synthesize_camera)
