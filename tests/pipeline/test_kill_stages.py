"""Reliability end to end: SIGKILL of `dvc repro` in the middle of each long stage other than
train_segmentation (that one is in test_reproducibility.py), on one copy of the session's smoke build
(tests/pipeline/conftest.py).

For each stage: `dvc repro --force --single-item <stage>` in a process group of its own, killed with
SIGKILL once the stage is visibly mid-run; then no output of the stage is half-written (each is
absent or complete: DVC removes them before it runs the stage), `dvc status` reports the stage as
changed, `dvc repro <stage>` finishes with the bytes of the uninterrupted build, and no staging file
(`.*.tmp-*`, `.*.old-*`) is left under data/, models/, metrics/ or checkpoints/.

`dvc repro` checks out, without running the stage, outputs that DVC holds in its cache (data/raw and
data/roughness; metrics/timing.json through the run cache, which skips only stages with uncached
non-metric outputs such as train_roughness): then the killed run's staging folder stays until the stage
runs again, and src/core/atomic.py's sweep on that run removes it; the test runs it (`--force -s`) to check."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from tests.helpers import copy_workspace, run

ROUGHNESS = "train_roughness@sgd-berhu"                  # the first entry of the optimizer x loss matrix
CHECKPOINT = Path("checkpoints/rough/sgd-berhu/last.pt")
STAGES = ("synthesize", "build_roughness", ROUGHNESS, "benchmark")
LEFTOVER_ROOTS = ("data", "models", "metrics", "checkpoints")


def _staged_file_under(pattern: str) -> Callable[[Path, str], bool]:
    """Trigger: the stage's staging folder (`data/<pattern>`) holds at least one file: mid-write."""
    def landed(repository: Path, log: str) -> bool:
        return any(path.is_file() for staging in (repository / "data").glob(pattern) for path in staging.rglob("*"))
    return landed


# stage -> when to kill it: something that shows it is running and has not written its outputs yet
TRIGGERS: dict[str, Callable[[Path, str], bool]] = {
    "synthesize": _staged_file_under(".raw.tmp-*"),
    "build_roughness": _staged_file_under(".roughness.tmp-*"),
    ROUGHNESS: lambda repository, log: (repository / CHECKPOINT).exists(),         # after epoch 1 of 2
    "benchmark": lambda repository, log: "benchmark: 3 networks x" in log,        # its first line, flushed
}


def _outputs(repository: Path, stage: str) -> list[str]:
    lock = yaml.safe_load((repository / "dvc.lock").read_text())
    return [out["path"] for out in lock["stages"][stage]["outs"]]


def _content(path: Path) -> str | None:
    """sha256 over the relative paths and bytes of a file or of every file under a folder; None if absent.
    For metrics/timing.json (measured times) only its structure: the keys and which records."""
    if not path.exists():
        return None
    if path.name == "timing.json":
        timing = json.loads(path.read_text())
        return json.dumps([sorted(timing), [(sorted(r), r["model"], r["size"], r["path"]) for r in timing["records"]]])
    digest = hashlib.sha256()
    for file in sorted(path.rglob("*")) if path.is_dir() else [path]:
        if file.is_file() and file.name != ".gitignore":           # DVC's own, rewritten after each run
            digest.update(file.relative_to(path).as_posix().encode() + b"\0" + file.read_bytes())
    return digest.hexdigest()


def _contents(repository: Path, stage: str) -> dict[str, str | None]:
    return {name: _content(repository / name) for name in _outputs(repository, stage)}


def _leftovers(repository: Path) -> list[str]:
    return sorted(path.relative_to(repository).as_posix() for root in LEFTOVER_ROOTS
                  for pattern in (".*.tmp-*", ".*.old-*") for path in (repository / root).rglob(pattern))


@pytest.fixture(scope="module")
def built(smoke_build, tmp_path_factory) -> tuple[Path, dict[str, dict[str, str | None]]]:
    """A copy of the built smoke workspace, and each of the four stages' outputs from that uninterrupted run."""
    target = copy_workspace(smoke_build.repository, tmp_path_factory.mktemp("killed") / "tsre")
    return target, {stage: _contents(target, stage) for stage in STAGES}


def _kill_mid_run(repository: Path, stage: str, timeout: float = 120) -> str:
    """`dvc repro --force --single-item <stage>` in its own process group, SIGKILLed as soon as the stage's
    trigger fires (or left to finish if it never does); returns what it printed."""
    log = repository.parent / "killed.log"
    environment = {**os.environ, "PYTHONUNBUFFERED": "1",
                   "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    with log.open("wb") as output:
        process = subprocess.Popen([sys.executable, "-m", "dvc", "repro", "--force", "--single-item", stage],
                                   cwd=repository, env=environment, start_new_session=True,
                                   stdout=output, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + timeout
    try:
        while process.poll() is None and not TRIGGERS[stage](repository, log.read_text(errors="replace")):
            assert time.monotonic() < deadline, f"{stage}: the kill trigger never fired"
            time.sleep(0.005)
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:      # it had already ended, with every process of its group
            pass
        process.wait()
    return log.read_text(errors="replace")


def _finished(repository: Path, stage: str, complete: dict[str, str | None]) -> bool:
    """Did the stage get to write all its outputs before the kill landed?"""
    if stage == ROUGHNESS:
        from src.train.checkpoint import read_checkpoint

        epochs = yaml.safe_load((repository / "params.yaml").read_text())["roughness_training"]["epochs"]
        if not (repository / CHECKPOINT).exists() or int(read_checkpoint(repository / CHECKPOINT)["epoch"]) >= epochs:
            return True
    return _contents(repository, stage) == complete


@pytest.mark.slow
@pytest.mark.parametrize("stage", STAGES)
def test_sigkill_mid_stage_then_repro_finishes_with_the_same_bytes(built, stage):
    repository, uninterrupted = built
    complete = uninterrupted[stage]
    assert all(complete.values()), f"the uninterrupted build left an output of {stage} missing"
    for _ in range(3):          # the kill must land before the stage has written its outputs; retry if not
        if stage == ROUGHNESS:     # the last checkpoint, and the kept training it would copy instead of training
            shutil.rmtree((repository / CHECKPOINT).parent, ignore_errors=True)
            shutil.rmtree(repository / "checkpoints/runs", ignore_errors=True)
        log = _kill_mid_run(repository, stage)
        assert f"Running stage '{stage}'" in log, log
        if not _finished(repository, stage, complete):
            break
    else:
        pytest.fail(f"{stage} finished before the kill landed, 3 times")

    after_kill = _contents(repository, stage)
    half_written = [name for name, content in after_kill.items() if content not in (None, complete[name])]
    assert not half_written, f"half-written outputs of {stage} after SIGKILL: {half_written}"
    status = run([sys.executable, "-m", "dvc", "status", stage], repository)
    assert f"{stage}:" in status, f"dvc status does not see the killed {stage} as changed:\n{status}"
    if stage in ("synthesize", "build_roughness"):
        assert _leftovers(repository), "the kill was meant to land mid-write, with the staging folder in place"

    # DVC's run cache would restore the uninterrupted run's outputs instead of running the stage: drop it
    shutil.rmtree(repository / ".dvc/cache/runs", ignore_errors=True)
    output = run([sys.executable, "-m", "dvc", "repro", stage], repository)
    assert _contents(repository, stage) == complete, f"{stage} gave other bytes after the kill and repro"
    if f"Stage '{stage}' is cached - skipping run, checking out outputs" in output:
        # outputs in DVC's cache (synthesize, build_roughness) are checked out without running the stage, so
        # nothing of ours ran to remove the killed run's staging folder: the stage's next run does
        output = run([sys.executable, "-m", "dvc", "repro", "--force", "--single-item", stage], repository)
    assert f"Running stage '{stage}'" in output
    if stage == ROUGHNESS:
        assert f"sgd-berhu: resumed from {CHECKPOINT} after epoch 1" in output, output
        assert "sgd-berhu epoch 1/" not in output and "sgd-berhu epoch 2/2" in output, "it trained epoch 1 again"
    assert _contents(repository, stage) == complete, f"{stage} gave other bytes after the kill and repro"
    assert not _leftovers(repository), "staging files left behind"
    assert "up to date" in run([sys.executable, "-m", "dvc", "status", stage], repository)
