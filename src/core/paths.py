"""Where the pipeline's stages read and write, relative to the repository root: the one definition
the stages, the report and dvc.yaml share (a test checks dvc.yaml's deps and outs against it)."""

from __future__ import annotations

from pathlib import Path

PARAMS = Path("params.yaml")                            # composed from conf/ (python -m src.params)
RAW = Path("data/raw")                                  # synthesize (the embedded default)
TERRAIN = Path("data/terrain")                          # build_terrain
TERRAIN_STATS = TERRAIN / "stats.json"
ROUGHNESS = Path("data/roughness")                      # build_roughness
CAMERA = Path("data/camera")                            # synthesize_camera: the held-out camera split
MODELS = Path("models")
SEGMENTATION_MODELS = MODELS / "seg"                    # train_segmentation@<network>
ROUGHNESS_MODELS = MODELS / "rough"                     # train_roughness@<optimizer>-<loss>
PRETRAINED_MODELS = MODELS / "pretrained"                # pretrain@<task>-<network> (App. C.1 stand-ins)
INIT_MODELS = MODELS / "init"                           # compare_init: comparison.json, <name>/ (Fig. C.2)
INIT_COMPARISON = INIT_MODELS / "comparison.json"
DEPLOYED = MODELS / "deployed"                          # export_model
CHECKPOINTS = Path("checkpoints")                       # resumable training state (not a DVC output)
RUN_CACHE = CHECKPOINTS / "runs"                        # finished trainings by fingerprint (src/train/reuse.py)
METRICS = Path("metrics")
SEGMENTATION_METRICS = METRICS / "segmentation.json"    # evaluate
ROUGHNESS_METRICS = METRICS / "roughness.json"          # evaluate
CAMERA_METRICS = METRICS / "camera.json"                # evaluate_camera
EVALUATION = Path("evaluation")                         # evaluate: confusion matrices, samples
TIMING = METRICS / "timing.json"                        # benchmark
TRAVERSE = Path("traverse")                             # traverse: <course>.jsonl, a line per frame
TRAVERSE_METRICS = METRICS / "traverse.json"
HEADLINE = METRICS / "headline.json"                    # headline: the few numbers `dvc metrics show` prints
REPORT = Path("reports/index.html")                     # report
BENCHMARKS = Path("reports/benchmarks")                 # python -m benchmarks.<name> (by hand)
SWEEPS = Path("reports/sweeps")                         # python -m src.sweep
REFERENCE = Path("reports/reference.json")              # python -m src.report.reference (by hand): the committed run
EXPERIMENTS = Path("experiments")                       # experiment@<name>: the study's experiments' tables


def segmentation_model(network: str, models: Path = MODELS) -> Path:
    """models/seg/<network>/: model.pt, history.tsv, summary.json (`models`: a copy of models/)."""
    return Path(models) / SEGMENTATION_MODELS.name / network


def roughness_model(optimizer: str, loss: str, models: Path = MODELS) -> Path:
    """models/rough/<optimizer>-<loss>/: model.pt, history.tsv, summary.json."""
    return Path(models) / ROUGHNESS_MODELS.name / f"{optimizer}-{loss}"


def pretrained_model(task: str, network: str, models: Path = MODELS) -> Path:
    """models/pretrained/<task>/<network>/: model.pt, history.tsv, summary.json of a source task."""
    return Path(models) / PRETRAINED_MODELS.name / task / network


def training_checkpoint(folder: Path) -> Path:
    """checkpoints/<seg|rough>/<name>/last.pt for the training that writes `folder` (models/<...>/<name>)."""
    return CHECKPOINTS / folder.parent.name / folder.name / "last.pt"


def experiment_table(name: str) -> Path:
    """experiments/<name>/: results.csv, summary.csv, their HTML and sweep.json of experiment@<name>."""
    return EXPERIMENTS / name


def experiment_jobs(name: str) -> Path:
    """checkpoints/experiments/<name>/<job>/: the jobs of experiment@<name> (resumable, not an output)."""
    return CHECKPOINTS / EXPERIMENTS.name / name
