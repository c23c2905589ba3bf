"""Stage experiment (foreach of the study's experiments): conf/experiment/<name>.yaml over the seeds,
on params.yaml's configuration -> experiments/<name>/ (results.csv, summary.csv, their HTML, sweep.json),
the jobs in checkpoints/experiments/<name>/ (src/train/experiment.py)."""

from __future__ import annotations

import argparse

from omegaconf import OmegaConf

from src.core import paths
from src.core.config import PARAMS_FILE, Params
from src.core.stage import run_stage
from src.train.experiment import experiment_names, run_experiment


def make_stage(name: str):
    def stage(params: Params) -> None:      # params: checked by run_stage; the experiment reads the tree
        del params
        table = run_experiment(name, OmegaConf.load(PARAMS_FILE), paths.experiment_table(name),
                               paths.experiment_jobs(name))
        print(f"experiment {name}: wrote {table.parent}/results.csv, summary.csv (over the seeds), sweep.json")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--name", required=True, choices=experiment_names())
    name = parser.parse_args().name
    run_stage(f"experiment {name}", make_stage(name))
