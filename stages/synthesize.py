"""Stage synthesize: the embedded default's raw data, in the public on-disk formats, on every core
($TSRE_WORKERS to set how many; the bytes are the same for any number)."""

from __future__ import annotations

from src.core import paths
from src.core.atomic import atomic_directory
from src.core.config import Params
from src.core.stage import run_stage
from src.data.parallel import worker_count
from src.data.synthetic.ade20k_writer import write_ade20k
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import write_opensurfaces


def synthesize(params: Params) -> None:
    config, seed, output = params.synthesize, params.seed, paths.RAW
    with atomic_directory(output) as staging:
        workers = worker_count()
        ade = write_ade20k(staging / "ade20k" / "ADEChallengeData2016", config.ade20k, seed, workers)
        surfaces = write_opensurfaces(staging / "opensurfaces", config.opensurfaces, seed, workers)
        patches = write_geomat(staging / "geomat", config.geomat, seed, workers)
    if params.data.source != "synthetic":
        print("synthesize: data.source is real, so the stages below read your roots, not this data")
    print(f"synthesize: wrote {output}/ade20k ({ade['images']} images), {output}/opensurfaces "
          f"({surfaces['photos']} photos), {output}/geomat ({patches['patches']} patches)")


if __name__ == "__main__":
    run_stage("synthesize", synthesize)
