"""A sweep checked before it starts: every job's settings composed and validated, and the results
folder checked, before Hydra launches the first job (a bad value in the fifth job must not surface
after four trainings, nor a sweep of nothing but failed jobs exit 0).

The jobs are expanded as Hydra's basic sweeper expands them (the experiment's `hydra.sweeper.params`,
then the command line's overrides, split into every combination) and each is composed as its launcher
will compose it (`load_sweep_config`), then read as SweepParams: the schema's rules name the key."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

from src.core.config import SweepParams, as_settings
from src.core.config.training import SweepSettings
from src.core.errors import ConfigError

BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"


def sweep_settings(config: DictConfig) -> SweepSettings:
    """The composed config's `sweep` section, its interpolations (camera_dir: ${data.camera_root})
    resolved against the whole tree first: the section alone does not hold what they point at."""
    return as_settings(SweepSettings, OmegaConf.to_container(config.sweep, resolve=True), "sweep")


def check_sweep(config_dir: Path, config_name: str, overrides: list[str]) -> tuple[list[list[str]], SweepSettings,
                                                                                     list[str]] | None:
    """Every job's overrides, the sweep's settings and its task overrides, once each job's settings
    passed the schema; a ConfigError naming the job otherwise. None for a command that runs no basic
    sweep (hydra.mode=RUN, another sweeper): its job checks its own settings when it starts.
    Hydra's own errors (an unknown key, a value it cannot parse) propagate as Hydra raises them."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.types import RunMode

    GlobalHydra.instance().clear()
    hydra = Hydra.create_main_hydra2("sweep", create_config_search_path(str(config_dir)))
    try:
        config = hydra.compose_config(config_name, overrides, run_mode=RunMode.MULTIRUN,
                                      with_log_configuration=False)
        if config.hydra.mode != RunMode.MULTIRUN or config.hydra.sweeper.get("_target_") != BASIC_SWEEPER:
            return None
        task = [str(line) for line in OmegaConf.to_container(config.hydra.overrides.task, resolve=False)]
        swept = [f"{key}={value}" for key, value in (config.hydra.sweeper.params or {}).items()]
        parsed = OverridesParser.create(config_loader=hydra.config_loader).parse_overrides([*swept, *task])
        jobs = [list(job) for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]
        for number, job in enumerate(jobs):
            job_config = hydra.config_loader.load_sweep_config(config, job)
            with open_dict(job_config):
                del job_config["hydra"]
            try:
                as_settings(SweepParams, job_config)
            except ConfigError as error:
                raise ConfigError(error.key, f"{error.problem} (job {number} of {len(jobs)}: "
                                             f"{' '.join(job)})") from None
        return jobs, sweep_settings(config), task
    finally:
        GlobalHydra.instance().clear()
