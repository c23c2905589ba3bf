"""Fig. C.2 (App. C.1), the compare_init stage: init_comparison.network fine-tuned from each weights file
of init_comparison.weights, over seeds 0 .. experiments.seeds - 1, at the experiments' sizes
(experiments.segmentation, as every experiment's points) -> models/init/<name>/ (seed 0's training),
models/init/comparison.json (every seed's kept-epoch scores) and models/init/curves.csv (every seed's
curve). With fewer than two files given there is nothing to compare: comparison.json says which are
missing."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

from omegaconf import OmegaConf

from src.core import paths
from src.core.atomic import atomic_directory, write_text
from src.core.config import Params, as_params
from src.core.outputs import InitComparison, write_output
from src.train.experiment import applied, parse_overrides
from src.train.jobs import segmentation_job
from src.train.sweep import labelled_histories

SCORES = ("val_mean_iou", "val_class_average_accuracy")
CURVES_FILE = "curves.csv"      # every seed's history, for the report's band over the seeds


def experiment_sized(params: Params) -> Params:
    """`params` at the sizes of experiments.segmentation, parsed and set as every experiment point's are."""
    overrides = parse_overrides(params.experiments.segmentation, "experiments")
    sized = applied(OmegaConf.create(asdict(params)), [(o.get_key_element(), "", o.value()) for o in overrides])
    return as_params(OmegaConf.to_container(sized))


def compare_init(params: Params) -> dict:
    """Train one network per given weights file and seed (the rest of segmentation_training
    unchanged); returns what comparison.json holds."""
    settings = params.init_comparison
    params = experiment_sized(params)
    given = settings.given
    trained = list(given) if len(given) >= 2 else []
    network, seeds = settings.network, range(params.experiments.seeds)
    results: dict[str, list[dict]] = {}
    histories: list[tuple[dict, Path]] = []
    with atomic_directory(paths.INIT_MODELS) as staging:
        for name in trained:
            results[name] = []
            for seed in seeds:
                training = replace(params.segmentation_training,
                                   pretrained={**params.segmentation_training.pretrained, network: given[name]})
                run = replace(params, seed=seed, segmentation_training=training)
                # seed 0 is the run the report draws; the others' folders stay with the checkpoints
                output = staging / name if seed == 0 else paths.CHECKPOINTS / "init" / name / f"seed-{seed}"
                last = segmentation_job(network, run, paths.TERRAIN, output,
                                        paths.training_checkpoint(paths.INIT_MODELS / f"{name}-seed-{seed}"))
                results[name].append({"seed": seed, **{key: last[key] for key in SCORES}})
                histories.append(({"name": name, "seed": seed}, output / "history.tsv"))
                print(f"compare_init: {network} from {name} ({given[name]}), seed {seed}: "
                      f"val mIoU {last['val_mean_iou']:.4f}")
        comparison = {"network": network, "given": list(given),
                      "not_given": [name for name in settings.weights if name not in given], "trained": trained,
                      "results": results}
        write_output(staging / paths.INIT_COMPARISON.name, InitComparison, comparison)
        if histories:
            write_text(staging / CURVES_FILE, labelled_histories(histories, ["name", "seed"]).to_csv(index=False))
    if not trained:
        print(f"compare_init: nothing to compare ({len(given)} of {len(settings.weights)} weights files given; "
              "set init_comparison.weights.<name>=PATH for two or more)")
    return comparison
