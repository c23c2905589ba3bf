"""Sweeps: many trainings from one command line, one results table at the end (Table B.4, Fig. 2, B.4, ...).

    python -m src.sweep optimizer=sgd,adam,rmsprop loss=berhu,euclidean
    python -m src.sweep +experiment=freeze                     # a study's experiment, over its seeds
    python -m src.sweep --collect outputs/sweeps/[<name>/]<timestamp>

docs/training.md ("Sweeps") says what each job writes, the checks before the first job, the `sweep`
settings (conf/sweep.yaml) and the launchers."""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import logging
import math
import re
import sys
import time
import traceback
import uuid
from datetime import datetime
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from src.core import paths
from src.core.atomic import write_json, write_text
from src.core.config import SweepParams, as_settings
from src.core.config.training import SweepSettings
from src.core.errors import DataError, UsageError, one_line_errors
from src.core.outputs import SWEEP_COLUMNS, SWEEP_METRICS, SweepResult, read_output, write_output
from src.core.owned_folder import check_replaceable, owned_folder
from src.train.sweep_check import sweep_settings
from src.train.sweep_summary import summarise

log = logging.getLogger(__name__)

METRICS = SWEEP_METRICS
RESULT_FILE = "result.json"
SWEEP_FILE = "sweep.json"
INCOMPLETE = ("JobIncomplete: the job started but wrote no result (still running, or killed: out of memory, "
              "out of time, interrupted)")
NAME_LIMIT = 80
COMMAND = "src.sweep"
OVERWRITE = "sweep.overwrite=true"
CONFIG_DIR = Path(__file__).resolve().parents[2] / "conf"


# ---------------------------------------------------------------------------------------------- names

def safe_name(text: str) -> str:
    """`text` as one file name: letters, digits and . _ , = + - only, at most NAME_LIMIT characters
    (a longer one is cut and ends in a hash of the whole), never empty, never hidden."""
    name = re.sub(r"[^A-Za-z0-9._,=+-]", "_", text).strip("._-")
    if len(name) > NAME_LIMIT:
        name = f"{name[:NAME_LIMIT - 9]}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"
    return name or "default"


def split_override(line: str) -> tuple[str, str]:
    """("key", "value") of a task override line: `+a.b=1` -> ("a.b", "1"); `~a` -> ("a", "")."""
    key, _, value = line.partition("=")
    return key.lstrip("+~"), value


def unquoted(value: str) -> str:
    """An override value without the quotes around it: `'a b'` -> `a b`."""
    return value[1:-1] if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"" else value


def name_from_overrides(overrides: list[str]) -> str:
    """The sweep's name made from its overrides, without the `sweep.*` and `hydra.*` settings."""
    kept = [f"{key}={value}" for key, value in map(split_override, overrides)
            if not key.startswith(("sweep.", "hydra.", "hydra/")) and key != "sweep"]
    return safe_name("__".join(kept)) if kept else "default"


def sweep_name(settings: SweepSettings, overrides: list[str]) -> str:
    return safe_name(settings.name) if settings.name else name_from_overrides(overrides)


def table_folder(settings: SweepSettings, overrides: list[str]) -> Path:
    """Where the sweep's table goes: <sweep.reports_dir>/<name>/, from where the sweep was started."""
    return resolve_path(settings.reports_dir, Path.cwd()) / sweep_name(settings, overrides)


def sweep_folder(name: str | None) -> str:
    """The part of hydra.sweep.dir (conf/sweep.yaml) a named sweep adds: `<name>/`; nothing without a name.
    (Every job resolves the sweep directory again from its own overrides: a name made from the sweep's
    overrides would differ from job to job, sweep.name does not.)"""
    return f"{safe_name(str(name))}/" if name else ""


OmegaConf.register_new_resolver("sweep_folder", sweep_folder, replace=True)


def one_line(error: BaseException) -> str:
    """`<ExceptionType>: <the first line of its message>`."""
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0] if lines else repr(error)}"


# ------------------------------------------------------------------------------------------------ a job

def launch_directory() -> Path:
    """Where the sweep was started: relative paths in the configuration are relative to it."""
    return Path(HydraConfig.get().runtime.cwd)


def resolve_path(value: str | Path, base: Path) -> Path:
    path = Path(value).expanduser()
    return path if path.is_absolute() else base / path


def dataset_directory(value: str, key: str, base: Path, builder: str) -> Path:
    path = resolve_path(value, base)
    if not (path / "stats.json").is_file():
        raise DataError(path, f"no dataset here (no stats.json): build it with `dvc repro {builder}` "
                              f"or point sweep.{key} at one")
    return path


def read_camera_split(params: SweepParams, value: str, base: Path):
    """The held-out camera split at sweep.camera_dir, read before any training, so that a missing or bad
    split fails the job before it trains (src/data/camera_split.py)."""
    from src.evaluation.camera import camera_split

    path = resolve_path(value, base)
    if not path.is_dir():
        raise DataError(path, "no camera split here: build it with `dvc repro synthesize_camera`, point "
                              "sweep.camera_dir at one, or set sweep.camera_dir=null")
    return camera_split(params, path)


def scores_on_camera(params: SweepParams, weights: Path, split) -> dict[str, float]:
    """The kept segmentation network at `weights` on the held-out camera split (src/evaluation/camera.py)."""
    from src.evaluation.camera import camera_scores
    from src.models.trained import load_segmentation

    return camera_scores(load_segmentation(params.model, params.models, weights, params.seed), split)


def train_and_evaluate(params: SweepParams, job_dir: Path, base: Path, progress: bool = True) -> dict:
    """The job's trainings (src.train.jobs, as the DVC stages run them); returns its metrics (None for
    a part sweep.stages left out)."""
    import torch

    from src.train.jobs import roughness_job, segmentation_job

    settings, network = params.sweep, params.model
    if settings.threads:
        torch.set_num_threads(settings.threads)
    params = dataclasses.replace(params, roughness_training=dataclasses.replace(params.roughness_training,
                                                                                network=network))
    metrics: dict[str, float | None] = dict.fromkeys(METRICS)
    if "segmentation" in settings.stages:
        terrain_dir = dataset_directory(settings.terrain_dir, "terrain_dir", base, "build_terrain")
        camera = read_camera_split(params, settings.camera_dir, base) if settings.camera_dir else None
        last = segmentation_job(network, params, terrain_dir, job_dir / "seg", job_dir / "checkpoints" /
                                "segmentation.pt", progress=progress, cache=base / paths.RUN_CACHE)
        metrics.update({key: last[key] for key in ("val_mean_iou", "val_class_average_accuracy")})
        log.info("segmentation %s: val mIoU %.4f, class-average accuracy %.4f", network, metrics["val_mean_iou"],
                 metrics["val_class_average_accuracy"])
        weights = job_dir / "seg" / "model.pt"
        if camera is not None:
            metrics.update(scores_on_camera(params, weights, camera))
            log.info("segmentation %s on the camera split: mIoU %.4f", network, metrics["camera_mean_iou"])
    else:
        weights = resolve_path(settings.segmentation_weights, base)
        if not weights.is_file():
            raise DataError(weights, "no such segmentation weights file (sweep.segmentation_weights)")
    if "roughness" in settings.stages:
        optimizer, loss = params.optimizer, params.loss
        roughness_dir = dataset_directory(settings.roughness_dir, "roughness_dir", base, "build_roughness")
        last, baseline = roughness_job(optimizer, loss, params, roughness_dir, weights, job_dir / "rough",
                                       job_dir / "checkpoints" / "roughness.pt", progress=progress,
                                       cache=base / paths.RUN_CACHE)
        metrics.update(val_rmse=last["val_rmse"], val_rmsle=last["val_rmsle"], val_range_ratio=last["val_range_ratio"],
                       baseline_val_rmse=baseline["val_rmse"])
        log.info("roughness %s-%s: val RMSE %.4f cm (mean baseline %.4f), RMSLE %.4f", optimizer, loss,
                 metrics["val_rmse"], metrics["baseline_val_rmse"], metrics["val_rmsle"])
    return {key: None if value is None else float(value) for key, value in metrics.items()}


def sweep_id(sweep_dir: Path) -> str | None:
    """The id ResultsTable gave this sweep when it started (None without the callback)."""
    try:
        return json.loads((sweep_dir / SWEEP_FILE).read_text(encoding="utf-8")).get("id")
    except (OSError, ValueError, AttributeError):
        return None


def run_job(cfg: DictConfig) -> dict:
    """One job of a Hydra sweep: its number, overrides and directory from Hydra, then execute_job."""
    hydra_cfg = HydraConfig.get()
    number = OmegaConf.select(hydra_cfg, "job.num", default=None)   # unset in a single run (hydra.mode=RUN)
    return execute_job(cfg, Path(hydra_cfg.runtime.output_dir), launch_directory(),
                       {"job": number, "overrides": list(hydra_cfg.overrides.task),
                        "sweep_id": sweep_id(Path(hydra_cfg.sweep.dir).absolute())})


def execute_job(cfg: DictConfig, job_dir: Path, base: Path, job: dict) -> dict:
    """Train and evaluate the job of configuration `cfg` in job_dir (relative paths from `base`) and
    write its result.json (`job`: its job number, overrides and sweep_id, then the metrics, seconds and
    error); never raises for a failure of the job itself."""
    started = time.perf_counter()
    result = {**job, "metrics": None, "seconds": None, "error": INCOMPLETE}
    number = job.get("job")
    write_output(job_dir / RESULT_FILE, SweepResult, result)   # what a killed job leaves behind
    try:
        metrics = train_and_evaluate(as_settings(SweepParams, cfg), job_dir, base)
        diverged = [key for key, value in metrics.items() if value is not None and not math.isfinite(value)]
        result["metrics"] = {key: None if key in diverged else value for key, value in metrics.items()}
        result["error"] = (f"NonFiniteMetric: {', '.join(diverged)} not finite (the training diverged)"
                           if diverged else None)
    except Exception as error:   # a failed job is a row of the table; the sweep goes on
        write_text(job_dir / "error.txt", traceback.format_exc())
        result["metrics"], result["error"] = None, one_line(error)
        log.error("job %s (%s) failed; its traceback: %s", number, " ".join(result["overrides"]),
                  job_dir / "error.txt")
    result["seconds"] = round(time.perf_counter() - started, 3)
    write_output(job_dir / RESULT_FILE, SweepResult, result)
    if result["error"]:
        log.error("job %s: %s", number, result["error"])
    return result


def task(cfg: DictConfig) -> dict:
    """The Hydra task: what the launchers run (and pickle, by name, for their workers)."""
    return run_job(cfg)


# conf/ by absolute path: Hydra would read a relative "../../conf" of module src.train.sweep as a Python
# package; an absolute path works from any directory.
main = hydra.main(config_path=str(CONFIG_DIR), config_name="sweep", version_base=None)(task)


# ------------------------------------------------------------------------------------------ the table

def read_results(sweep_dir: Path, wanted_id: str | None) -> tuple[list[dict], int]:
    """The result.json of every job of sweep `wanted_id` under `sweep_dir` (any sweep when None),
    sorted by job number; and how many results of other (older) sweeps were left out."""
    rows, others = [], 0
    for path in sorted(sweep_dir.rglob(RESULT_FILE)):
        if ".submitit" in path.relative_to(sweep_dir).parts:
            continue
        try:
            result = read_output(sweep_dir, path.relative_to(sweep_dir).as_posix(), SweepResult)
        except (OSError, DataError) as error:
            result = {"job": None, "overrides": [], "metrics": None, "seconds": None, "sweep_id": wanted_id,
                      "error": f"UnreadableResult: {path.name}: {error}"}
        if wanted_id is not None and result.get("sweep_id") != wanted_id:
            others += 1
            continue
        rows.append({**result, "dir": path.parent.relative_to(sweep_dir).as_posix()})
    rows.sort(key=lambda row: (row["job"] is None, row["job"] if isinstance(row["job"], int) else 0, row["dir"]))
    return rows, others


def results_frame(rows: list[dict]):
    """One row per job: job, the swept keys, the metrics, seconds, error, overrides."""
    import pandas as pd

    values = [{key: unquoted(value) for key, value in map(split_override, row.get("overrides") or [])}
              for row in rows]
    keys = list(dict.fromkeys(key for row in values for key in row))
    fixed = ("job", *SWEEP_COLUMNS)
    known = [row for row in values if row] or [{}]   # an unreadable result.json tells no overrides
    swept = [key for key in keys if key not in fixed and len({row.get(key) for row in known}) > 1]
    records = []
    for row, overrides in zip(rows, values, strict=True):
        metrics = row.get("metrics") or {}
        records.append({"job": row.get("job"), **{key: overrides.get(key) for key in swept},
                        **{key: metrics.get(key) for key in METRICS}, "seconds": row.get("seconds"),
                        "error": row.get("error"), "overrides": " ".join(row.get("overrides") or [])})
    return pd.DataFrame.from_records(records, columns=["job", *swept, *SWEEP_COLUMNS])


def html_table(frame, classes: str) -> str:
    """One <table> of `frame`, every value escaped, missing values empty."""
    shown = frame.astype(object).where(frame.notna(), None).map(lambda value: "" if value is None else value)
    return shown.to_html(index=False, escape=True, na_rep="", border=0, classes=classes,
                         float_format=lambda value: f"{value:.4g}") + "\n"


TRAINING_DIRS = {"segmentation": "seg", "roughness": "rough"}     # a job's trainings, under its directory


def labelled_histories(histories: list[tuple[dict, Path]], labels: list[str]):
    """Several history.tsv files as one table: one row per file and epoch, each file's `labels` (a
    dict of column -> value beside its path) first, then the history's columns."""
    import pandas as pd

    frames = [pd.read_csv(path, sep="\t").assign(**label) for label, path in histories]
    if not frames:
        return pd.DataFrame(columns=[*labels, "epoch"])
    curves = pd.concat(frames, ignore_index=True)
    return curves[[*labels, *(column for column in curves.columns if column not in labels)]]


def training_curves(job_dirs: dict[int, Path]):
    """One row per job, training and epoch: `job`, `part` (segmentation | roughness), then the columns
    of the training's history.tsv (epoch, train_loss, the val metrics). The curves the report draws
    over the seeds."""
    return labelled_histories([({"job": job, "part": part}, history) for job, directory in job_dirs.items()
                               for part, name in TRAINING_DIRS.items()
                               if (history := directory / name / "history.tsv").is_file()], ["job", "part"])


def write_table(rows: list[dict], table_dir: Path, info: dict | None = None, curves=None) -> Path:
    """results.csv / results.html (one row per job), summary.csv / summary.html (one row per
    setting, over its seeds: src/train/sweep_summary.py), the sweep's sweep.json (`info`: its
    name, thesis figure, reference setting, overrides) and, when given, curves.csv (training_curves)
    in `table_dir`, together; a `table_dir` with files this command did not write is refused unless
    info["overwrite"] (src/core/owned_folder.py)."""
    info = info or {}
    frame = results_frame(rows)
    swept = [column for column in frame.columns if column not in ("job", *SWEEP_COLUMNS)]
    summary = summarise(frame, swept, info.get("reference") or {})
    with owned_folder(table_dir, COMMAND, OVERWRITE, bool(info.get("overwrite"))) as staging:
        write_json(staging / SWEEP_FILE, info)
        write_text(staging / "results.csv", frame.to_csv(index=False))
        write_text(staging / "results.html", html_table(frame, "sweep-results"))
        write_text(staging / "summary.csv", summary.to_csv(index=False))
        write_text(staging / "summary.html", html_table(summary, "sweep-summary"))
        if curves is not None:
            write_text(staging / "curves.csv", curves.to_csv(index=False))
    return table_dir / "results.csv"


OUTCOME: dict = {}     # the last table collect() wrote: jobs, failed, table (cli's exit status)


def collect(sweep_dir: Path) -> Path:
    """Write the table of the sweep in `sweep_dir` (its sweep.json says where); returns the CSV's path."""
    sweep_dir = Path(sweep_dir).absolute()
    try:
        info = json.loads((sweep_dir / SWEEP_FILE).read_text(encoding="utf-8"))
        table_dir = Path(info["table_dir"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise DataError(sweep_dir / SWEEP_FILE, f"not a sweep directory of src.sweep ({error})") from error
    rows, others = read_results(sweep_dir, info.get("id"))
    path = write_table(rows, table_dir, info)
    failed = sum(1 for row in rows if row.get("error"))
    OUTCOME.update(jobs=len(rows), failed=failed, table=path)
    summary = f"{len(rows)} jobs, {failed} failed"
    if others:
        summary += f"; {others} results of earlier sweeps in that directory left out"
    log.info("sweep results (%s): %s", summary, path)
    print(f"sweep results ({summary}): {path} and {path.with_suffix('.html')}; over the seeds: "
          f"{path.with_name('summary.csv')}", flush=True)
    print(f"jobs in {sweep_dir}", flush=True)
    return path


class ResultsTable(Callback):
    """Hydra callback, in the launching process: names the sweep when it starts (sweep.json in the
    sweep directory) and writes the results table when every job has returned."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir)).absolute()
        settings, overrides = sweep_settings(config), list(config.hydra.overrides.task)
        write_json(sweep_dir / SWEEP_FILE, {"id": uuid.uuid4().hex, "name": sweep_name(settings, overrides),
                                            "table_dir": str(table_folder(settings, overrides)),
                                            "overwrite": settings.overwrite, "figure": settings.figure,
                                            "reference": dict(settings.reference), "overrides": overrides,
                                            "started": datetime.now().isoformat(timespec="seconds")})

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        collect(Path(str(config.hydra.sweep.dir)))


# ------------------------------------------------------------------------------------- command line

def checked_sweep(argv: list[str]) -> None:
    """Every job's settings checked (src/train/sweep_check.py) and the table folder replaceable, before
    Hydra starts; Hydra's own complaints about the overrides become one line too."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from src.params import hydra_problem
    from src.train.sweep_check import check_sweep

    try:
        checked = check_sweep(CONFIG_DIR, "sweep", argv)
    except (HydraException, OmegaConfBaseException) as error:
        raise UsageError(hydra_problem(error)) from None
    if checked is not None:
        _, settings, task = checked
        check_replaceable(table_folder(settings, task), COMMAND, OVERWRITE, settings.overwrite)


def exit_status() -> None:
    """A sweep with a failed job ends with one error line and exit status 1, after its table."""
    if OUTCOME.get("failed"):
        raise UsageError(f"{OUTCOME['failed']} of {OUTCOME['jobs']} jobs failed (their errors are in "
                         f"{OUTCOME['table']})")


def cli(argv: list[str] | None = None) -> None:
    """`python -m src.sweep <overrides>` (a Hydra multirun) or `python -m src.sweep --collect DIR`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    OUTCOME.clear()
    if argv[:1] == ["--collect"]:
        parser = argparse.ArgumentParser(prog="python -m src.sweep --collect",
                                         description="Rewrite the results table of a sweep directory.")
        parser.add_argument("sweep_dir", type=Path)
        with one_line_errors("sweep"):
            collect(parser.parse_args(argv[1:]).sweep_dir)
            exit_status()
        return
    with one_line_errors("sweep"):
        checked_sweep(argv)
    sys.argv = [sys.argv[0], *argv]
    main()
    with one_line_errors("sweep"):
        exit_status()
