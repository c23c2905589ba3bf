"""Reliability end to end, on one copy of the session's smoke build (tests/pipeline/conftest.py):

* reproducibility: `dvc repro --force` (checkpoints removed, so everything is retrained) gives
  bitwise-identical outputs and equal dvc.lock hashes for every stage except the ones in EXEMPT (and
  the experiments' tables, equal but for the seconds each job took);
* faults: `dvc repro` killed with SIGKILL in the middle of train_segmentation, then `dvc repro` again,
  finishes, resumes from the last checkpoint, gives the same bytes as the uninterrupted run, and
  leaves no staging file behind."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from src.core import paths
from tests.helpers import copy_workspace, run

# Stages whose outputs legitimately differ between two runs of the same code, params and data.
EXEMPT = {
    "benchmark": "metrics/timing.json holds measured inference times, which vary from run to run",
    "headline": "metrics/headline.json holds the best measured frame rates",
    "report": "reports/index.html embeds metrics/timing.json and the date it was built",
}
# The experiments' tables hold each job's seconds (results.csv / .html): compared without that column.
TIMED_TABLES = "experiment@"
OUTPUT_ROOTS = ("data", "models", "metrics", "reports", "evaluation", "experiments")


@pytest.fixture(scope="module")
def built(smoke_build, tmp_path_factory) -> Path:
    """A smoke copy of the project, built with `dvc repro`: a copy of the session's build, to change."""
    return copy_workspace(smoke_build.repository, tmp_path_factory.mktemp("reproducible") / "tsre")


def _lock_outputs(repository: Path) -> dict[str, dict[str, str]]:
    """{stage: {output path: md5}} from dvc.lock."""
    lock = yaml.safe_load((repository / "dvc.lock").read_text())
    return {stage: {out["path"]: out["md5"] for out in entry.get("outs", [])}
            for stage, entry in lock["stages"].items()}


def _file_digests(repository: Path, paths) -> dict[str, str]:
    """sha256 of every file under (or at) each of `paths`, by path relative to the repository."""
    digests = {}
    for name in paths:
        path = repository / name
        for file in sorted(path.rglob("*")) if path.is_dir() else [path]:
            if file.is_file():
                digests[file.relative_to(repository).as_posix()] = hashlib.sha256(file.read_bytes()).hexdigest()
    return digests


def _without_seconds(digests: dict[str, str], repository: Path) -> dict[str, str]:
    """`digests` with each experiment results table replaced by the digest of its rows without the
    seconds column, and its HTML rendering of the same rows left out."""
    import pandas as pd

    kept = {}
    for path, digest in digests.items():
        if path.startswith(paths.EXPERIMENTS.as_posix()) and path.endswith("results.html"):
            continue
        if path.startswith(paths.EXPERIMENTS.as_posix()) and path.endswith("results.csv"):
            rows = pd.read_csv(repository / path).drop(columns="seconds").to_csv(index=False)
            digest = hashlib.sha256(rows.encode()).hexdigest()
        kept[path] = digest
    return kept


def _staging_leftovers(repository: Path) -> list[str]:
    return [p.relative_to(repository).as_posix() for root in OUTPUT_ROOTS
            for p in (repository / root).rglob(".*tmp-*")]


@pytest.mark.slow
def test_forced_rerun_gives_the_same_bytes_except_the_timing_benchmark(built):
    first = _lock_outputs(built)
    assert set(EXEMPT) <= set(first)
    compared = [path for stage, outs in first.items() if stage not in EXEMPT for path in outs]
    before = _without_seconds(_file_digests(built, compared), built)
    # else the trainings would just reload their last epoch, or copy a run kept by the first build
    # (checkpoints/runs/). Within the rerun, the experiments' shared points reuse the runs trained
    # earlier in it, as in every `dvc repro`: each distinct training runs again.
    shutil.rmtree(built / "checkpoints")
    output = run([sys.executable, "-m", "dvc", "repro", "--force"], built)
    for stage in first:
        assert f"Running stage '{stage}'" in output
    second = _lock_outputs(built)
    assert set(second) == set(first)
    after = _without_seconds(_file_digests(built, compared), built)
    changed = sorted(path for path, digest in after.items() if before.get(path) != digest)
    assert not changed and set(after) == set(before), f"not reproducible: {changed}"
    for stage in first:
        if stage not in EXEMPT and not stage.startswith(TIMED_TABLES):
            assert second[stage] == first[stage], f"dvc.lock hashes of {stage} differ"
    assert not _staging_leftovers(built)


def _kill_when_checkpointed(repository: Path, checkpoint: Path, timeout: float = 300) -> None:
    """Start `dvc repro` of train_segmentation@segnet, SIGKILL its whole process group as soon as the
    first epoch's checkpoint appears."""
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    process = subprocess.Popen([sys.executable, "-m", "dvc", "repro", "--force", "-s", "train_segmentation@segnet"],
                               cwd=repository, env={**os.environ, "PATH": path}, start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout
    try:
        while not checkpoint.exists():
            assert process.poll() is None, "the stage ended before writing a checkpoint"
            assert time.monotonic() < deadline, "no checkpoint appeared"
            time.sleep(0.005)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@pytest.mark.slow
def test_sigkill_mid_training_then_repro_resumes_and_finishes(built):
    from src.train.checkpoint import read_checkpoint

    run([sys.executable, "-m", "dvc", "repro"], built)      # up to date (a no-op after the test above)
    trained = _file_digests(built, ["models/seg/segnet"])
    epochs = yaml.safe_load((built / "params.yaml").read_text())["segmentation_training"]["epochs"]
    assert epochs >= 2
    checkpoint = built / "checkpoints/seg/segnet/last.pt"
    for _ in range(3):    # the kill must land before the last epoch is checkpointed; retry if it did not
        shutil.rmtree(checkpoint.parent, ignore_errors=True)
        shutil.rmtree(built / "checkpoints/runs", ignore_errors=True)    # else it copies the kept training
        _kill_when_checkpointed(built, checkpoint)
        killed_at = int(read_checkpoint(checkpoint)["epoch"])
        if killed_at < epochs:
            break
    assert killed_at < epochs, "the kill never landed before the last epoch"

    # DVC's run cache would restore the first run's outputs instead of running the stage: drop it
    shutil.rmtree(built / ".dvc/cache/runs", ignore_errors=True)
    output = run([sys.executable, "-m", "dvc", "repro"], built)
    assert "Running stage 'train_segmentation@segnet'" in output
    assert f"segnet epoch {killed_at}/{epochs}" not in output, "training started again instead of resuming"
    assert f"segnet epoch {killed_at + 1}/{epochs}" in output and f"segnet epoch {epochs}/{epochs}" in output
    assert _file_digests(built, ["models/seg/segnet"]) == trained, "the resumed run gave other bytes"
    assert "Running stage 'train_roughness" not in output      # same weights: nothing downstream reruns
    assert not _staging_leftovers(built)
    assert "up to date" in run([sys.executable, "-m", "dvc", "status"], built)
