"""dvc.yaml says what each stage runs and writes: every project module a stage imports is one of its
deps (else DVC would not rerun it when that code changes), and its outputs are the paths of src/core/paths.py."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from src.core import paths
from src.core.config.models import TRAINED_NETWORKS
from src.core.config.training import PIPELINE_EXPERIMENTS
from src.evaluation.run import ROUGHNESS_GRID
from src.train.experiment import experiment_names
from tests.helpers import REPOSITORY

STAGE_MODULES = ("synthesize", "synthesize_camera", "build_terrain", "build_roughness", "pretrain",
                 "train_segmentation", "compare_init", "train_roughness", "experiment", "export_model", "evaluate",
                 "evaluate_camera", "benchmark", "traverse", "headline", "report")

# In one fresh interpreter: import each stage module with no project module loaded, and list the
# project files that the import brought in.
IMPORTED_FILES = """
import importlib, json, sys
from pathlib import Path
root, found = Path.cwd(), {}
for name in sys.argv[1:]:
    for module in [m for m in sys.modules if m.split(".")[0] in ("src", "stages")]:
        del sys.modules[module]
    importlib.import_module(f"stages.{name}")
    found[name] = sorted({Path(m.__file__).resolve().relative_to(root).as_posix() for key, m in sys.modules.items()
                          if key.split(".")[0] in ("src", "stages") and getattr(m, "__file__", None)})
print(json.dumps(found))
"""


def stages() -> dict:
    return yaml.safe_load((REPOSITORY / "dvc.yaml").read_text(encoding="utf-8"))["stages"]


def only_a_docstring(path: str) -> bool:
    body = ast.parse((REPOSITORY / path).read_text(encoding="utf-8")).body
    return all(isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) for node in body)


@pytest.fixture(scope="module")
def imported_files() -> dict[str, list[str]]:
    result = subprocess.run([sys.executable, "-c", IMPORTED_FILES, *STAGE_MODULES], cwd=REPOSITORY,
                            capture_output=True, text=True, check=True)
    return json.loads(result.stdout)


@pytest.mark.parametrize("module", STAGE_MODULES)
def test_every_project_file_a_stage_imports_is_one_of_its_deps(imported_files, module):
    deps = covered(module)
    missing = [file for file in imported_files[module] if not only_a_docstring(file)
               and not any(file == dep or file.startswith(f"{dep}/") for dep in deps)]
    assert not missing, f"dvc.yaml stage {module} runs code it does not list in deps: {missing}"


TRAINING_STAGES = ("pretrain", "train_segmentation", "train_roughness", "compare_init", "experiment")


def covered(stage: str) -> list[str]:
    entry = stages()[stage]
    return [dep.rstrip("/") for dep in (entry.get("do") or entry)["deps"] if isinstance(dep, str)]


def depends_on(stage: str, path: Path) -> bool:
    """The stage lists the file, or a folder it is in."""
    return any(path.as_posix() == dep or path.as_posix().startswith(f"{dep}/") for dep in covered(stage))


@pytest.mark.parametrize("stage", TRAINING_STAGES)
def test_a_training_stage_lists_the_code_the_fingerprint_hashes_and_nothing_training_never_runs(stage):
    """The code hash (src/train/code_hash.py) and DVC agree: an edit that makes a checkpoint stale reruns
    the stage, and an edit to the Caffe importer, the deployment, the report or a benchmark leaves it."""
    from src.train.code_hash import training_sources

    deps = covered(stage)
    hashed = [path.relative_to(REPOSITORY).as_posix() for path in training_sources()]
    missing = [file for file in hashed if not only_a_docstring(file)
               and not any(file == dep or file.startswith(f"{dep}/") for dep in deps)]
    assert not missing, f"dvc.yaml stage {stage} does not list code its trainings run: {missing}"
    never_run = ("src/caffe_import", "src/deploy", "src/report", "src/robot", "src/inference", "benchmarks")
    assert not [dep for dep in deps if dep.startswith(never_run) or dep in ("src", "src/models/caffe")]


def outputs(entry: dict) -> set[str]:
    body = entry.get("do") or entry
    entries = [out for key in ("outs", "metrics") for out in body.get(key, [])]
    return {next(iter(out)) if isinstance(out, dict) else out for out in entries}


def test_the_outputs_are_the_paths_the_code_writes():
    pipeline = stages()
    assert outputs(pipeline["synthesize"]) == {paths.RAW.as_posix()}
    assert outputs(pipeline["build_terrain"]) == {paths.TERRAIN.as_posix()}
    assert outputs(pipeline["build_roughness"]) == {paths.ROUGHNESS.as_posix()}
    pretrained = paths.pretrained_model("${item.task}", "${item.network}")
    assert outputs(pipeline["pretrain"]) == {(pretrained / name).as_posix()
                                             for name in ("model.pt", "summary.json", "history.tsv")}
    segmentation = paths.segmentation_model("${item}")
    assert outputs(pipeline["train_segmentation"]) == {(segmentation / name).as_posix()
                                                       for name in ("model.pt", "summary.json", "history.tsv")}
    roughness = paths.roughness_model("${item.optimizer}", "${item.loss}")
    assert outputs(pipeline["train_roughness"]) == {(roughness / name).as_posix()
                                                    for name in ("model.pt", "summary.json", "history.tsv")}
    assert outputs(pipeline["export_model"]) == {(paths.DEPLOYED / name).as_posix()
                                                 for name in ("model.pt", "model.onnx", "summary.json")}
    assert outputs(pipeline["evaluate"]) == {p.as_posix() for p in (paths.SEGMENTATION_METRICS, paths.ROUGHNESS_METRICS,
                                                                    paths.EVALUATION)}
    assert outputs(pipeline["benchmark"]) == {paths.TIMING.as_posix()}
    assert outputs(pipeline["traverse"]) == {paths.TRAVERSE.as_posix(), paths.TRAVERSE_METRICS.as_posix()}
    assert outputs(pipeline["experiment"]) == {paths.experiment_table("${item}").as_posix()}
    assert outputs(pipeline["headline"]) == {paths.HEADLINE.as_posix()}
    assert outputs(pipeline["report"]) == {paths.REPORT.as_posix()}


def test_the_default_profile_fine_tunes_from_the_weights_the_pretrain_stage_writes():
    pipeline, params = stages(), yaml.safe_load((REPOSITORY / paths.PARAMS).read_text(encoding="utf-8"))
    written = {paths.pretrained_model(item["task"], item["network"]) / "model.pt"
               for item in pipeline["pretrain"]["foreach"].values()}
    starts = {Path(path) for path in [*params["segmentation_training"]["pretrained"].values(),
                                      *params["init_comparison"]["weights"].values()] if path}
    assert starts and starts <= written
    assert {(paths.pretrained_model("scenes", network) / "model.pt").as_posix() for network in TRAINED_NETWORKS} <= set(
        pipeline["experiment"]["do"]["deps"])


def test_the_pipeline_runs_the_experiments_the_report_reads():
    pipeline = stages()
    assert tuple(pipeline["experiment"]["foreach"]) == PIPELINE_EXPERIMENTS
    assert set(PIPELINE_EXPERIMENTS) <= set(experiment_names())
    assert all(depends_on("report", paths.experiment_table(name)) for name in PIPELINE_EXPERIMENTS)


def test_the_trained_grid_is_the_one_the_code_evaluates():
    pipeline = stages()
    assert tuple(pipeline["train_segmentation"]["foreach"]) == TRAINED_NETWORKS
    matrix = pipeline["train_roughness"]["matrix"]
    assert ROUGHNESS_GRID == tuple((o, loss) for o in matrix["optimizer"] for loss in matrix["loss"])
    assert all(depends_on("evaluate", paths.segmentation_model(n) / "model.pt") for n in TRAINED_NETWORKS)
    assert all(depends_on("evaluate", paths.roughness_model(o, loss) / "model.pt") for o, loss in ROUGHNESS_GRID)
