"""Stage synthesize: the embedded default's raw data, in the public on-disk formats."""

from __future__ import annotations

from pathlib import Path

from src.atomic import atomic_directory
from src.data.synthetic.ade20k_writer import write_ade20k
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import write_opensurfaces
from src.stage import run_stage

OUTPUT = Path("data/raw")


def synthesize(params: dict) -> None:
    config, seed = params["synthesize"], int(params["seed"])
    with atomic_directory(OUTPUT) as staging:
        ade = write_ade20k(staging / "ade20k" / "ADEChallengeData2016", config["ade20k"], seed)
        surfaces = write_opensurfaces(staging / "opensurfaces", config["opensurfaces"], seed)
        patches = write_geomat(staging / "geomat", config["geomat"], seed)
    if params["data"]["source"] != "synthetic":
        print("synthesize: data.source is real, so the stages below read your roots, not this data")
    print(f"synthesize: wrote {OUTPUT}/ade20k ({ade['images']} images), {OUTPUT}/opensurfaces "
          f"({surfaces['photos']} photos), {OUTPUT}/geomat ({patches['patches']} patches)")


if __name__ == "__main__":
    run_stage("synthesize", synthesize)
