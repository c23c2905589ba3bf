"""One of the study's experiments as a pipeline stage (dvc.yaml `experiment@<name>`): the settings of
conf/experiment/<name>.yaml over the seeds, on params.yaml's configuration, into the same table as
`python -m src.sweep +experiment=<name>` writes (results, summary over the seeds, sweep.json).

The experiment file says what a figure compares: its `sweep` table and `hydra.sweeper.params`, in
Hydra's sweep syntax, expanded here by Hydra's own override parser in the basic sweeper's order (so
job numbers match a hand sweep). params.yaml says everything else: the profile, the data, and
`experiments`: the seeds and the sizes every point of a part trains at (`experiments.segmentation`,
`experiments.roughness`: overrides the profile sets so that the whole set fits `make repro`'s budget;
the table's sweep.json and the report name them). params.yaml's values are resolved, so a swept key
does not move a key that interpolates it in conf/ (only `roughness_training.network: ${model}` does
there, and a job trains the branch on its own `model` anyway). The points run one after the other,
each in checkpoints/experiments/<name>/<job>/ (resumed after a kill); a training that another point,
another experiment or `dvc repro` already finished with the same fingerprint is copied
(src/train/reuse.py). A job that fails is a row with its error, as in a sweep, and the others go on."""

from __future__ import annotations

import itertools
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from src.core.config import SweepParams, as_settings
from src.core.errors import ConfigError
from src.train.sweep import execute_job, training_curves, write_table

EXPERIMENTS_DIR = Path(__file__).resolve().parents[2] / "conf" / "experiment"
SWEEP_DEFAULTS = EXPERIMENTS_DIR.parent / "sweep.yaml"
PARTS = ("segmentation", "roughness")


def experiment_names() -> list[str]:
    """The experiments conf/experiment/ defines, by file name."""
    return sorted(path.stem for path in EXPERIMENTS_DIR.glob("*.yaml"))


def parse_overrides(lines: list[str], source: str) -> list:
    """Hydra's parsed overrides of `lines`; a line it cannot read is a ConfigError naming `source`."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        return OverridesParser.create().parse_overrides(list(lines))
    except HydraException as error:
        raise ConfigError(source, str(error).splitlines()[0]) from error


def experiment_config(name: str, params: DictConfig) -> tuple[DictConfig, dict[str, str]]:
    """params.yaml's tree with conf/sweep.yaml's `sweep` defaults and the experiment's settings on top,
    resolved; and the experiment's swept keys -> their sweep (e.g. "0.25,0.0", "range(0,3)")."""
    path = EXPERIMENTS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError("experiment", f"{name!r}: no conf/experiment/{name}.yaml "
                                        f"(known: {', '.join(experiment_names())})")
    experiment = OmegaConf.load(path)
    sweeper = OmegaConf.select(experiment, "hydra.sweeper.params")
    if not sweeper:
        raise ConfigError(f"conf/experiment/{name}.yaml", "has no hydra.sweeper.params: nothing to compare")
    body = OmegaConf.masked_copy(experiment, [key for key in experiment if key not in ("hydra", "defaults")])
    defaults = OmegaConf.create({"sweep": OmegaConf.load(SWEEP_DEFAULTS).sweep})
    config = OmegaConf.merge(params, defaults, body, {"hydra": {"sweeper": {"params": sweeper}}})
    OmegaConf.resolve(config)
    swept = {str(key): str(value) for key, value in config.hydra.sweeper.params.items()}
    del config["hydra"]
    return config, swept


def expand(swept: dict[str, str], source: str) -> list[list[tuple[str, str, object]]]:
    """Every combination of the swept values, as Hydra's basic sweeper orders them (the last key
    varies fastest): per point, (key, value as the override writes it, parsed value)."""
    choices = []
    for override in parse_overrides([f"{key}={value}" for key, value in swept.items()], source):
        key = override.get_key_element()
        if override.is_sweep_override():
            choices.append([(key, text, value) for text, value in
                            zip(override.sweep_string_iterator(), override.sweep_iterator(), strict=True)])
        else:
            choices.append([(key, override.get_value_element_as_str(), override.value())])
    return [list(point) for point in itertools.product(*choices)]


def sizes(config: DictConfig, stages: list[str]) -> list[str]:
    """The size overrides (`experiments.<part>`) of the parts this experiment trains, in PARTS order."""
    return [line for part in PARTS if part in stages for line in config.experiments[part]]


def applied(config: DictConfig, overrides: list[tuple[str, str, object]]) -> DictConfig:
    """A copy of `config` with each (key, _, value) set."""
    point = config.copy()
    for key, _, value in overrides:
        OmegaConf.update(point, key, value, merge=False)
    return point


def run_experiment(name: str, params: DictConfig, table_dir: Path, work_dir: Path, base: Path = Path(".")) -> Path:
    """Run experiment `name` on `params` (params.yaml's tree): every point into work_dir/<job>/, then
    the table into table_dir (results.csv, summary.csv, their HTML, sweep.json, and curves.csv: every
    training's validation metrics per epoch). Every point's settings are checked before the first
    trains. Returns results.csv."""
    config, swept = experiment_config(name, params)
    stages = list(config.sweep.stages)
    fixed = [(o.get_key_element(), o.get_value_element_as_str(), o.value())
             for o in parse_overrides(sizes(config, stages), "experiments")]
    points = [[*fixed, *point] for point in expand(swept, f"conf/experiment/{name}.yaml")]
    configs = [applied(config, point) for point in points]
    for point in configs:
        as_settings(SweepParams, point)                  # a bad value stops here, before any training
    rows = []
    for number, (point, point_config) in enumerate(zip(points, configs, strict=True)):
        overrides = [f"{key}={text}" for key, text, _ in point]
        print(f"experiment {name}: job {number + 1}/{len(points)}: {' '.join(overrides)}", flush=True)
        result = execute_job(point_config, work_dir / str(number), base,
                             {"job": number, "overrides": overrides, "sweep_id": None})
        print(f"experiment {name}: job {number + 1} done in {result['seconds']:.1f} s"
              + (f" ({result['error']})" if result["error"] else ""), flush=True)
        rows.append({**result, "dir": str(number)})
    failed = sum(1 for row in rows if row["error"])
    print(f"experiment {name}: {len(rows)} jobs in {sum(row['seconds'] for row in rows):.0f} s, {failed} failed"
          + (" (their errors are in results.csv; the summary counts them)" if failed else ""), flush=True)
    info = {"name": name, "figure": config.sweep.figure, "reference": dict(config.sweep.reference),
            "stage": f"experiment@{name}", "sizes": [f"{key}={text}" for key, text, _ in fixed],
            "seeds": config.experiments.seeds, "table_dir": table_dir.as_posix()}
    finished = {row["job"]: work_dir / row["dir"] for row in rows if not row["error"]}   # a failed job's: stale
    return write_table(rows, table_dir, info, training_curves(finished))
