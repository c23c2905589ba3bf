"""Sharing results between machines: the smoke pipeline built (a copy of the session's build,
tests/pipeline/conftest.py), `dvc push` to a local-folder remote, and a fresh `git clone` + `dvc pull`
gets the same bytes with nothing left to rebuild."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tests.helpers import copy_workspace, run, tree_digest

OUTPUTS = ("data/raw", "data/terrain", "data/roughness")
# an identity and no signing, so that commits work on a bare CI machine and on a developer's alike
GIT = ("git", "-c", "user.name=TSRE tests", "-c", "user.email=tests@tsre.invalid", "-c", "commit.gpgsign=false")
DVC = (sys.executable, "-m", "dvc")


def commit(repository: Path, message: str, *paths: str) -> None:
    run([*GIT, "add", *(paths or ["--all"])], repository)
    run([*GIT, "commit", "-q", "-m", message], repository)


@pytest.mark.slow
def test_pushed_results_pull_into_a_fresh_clone_with_nothing_to_rebuild(smoke_build, tmp_path):
    # each "machine" gets its own DVC site cache and no user- or system-wide DVC config (a developer's
    # default remote or shared cache must not leak in)
    no_config = tmp_path / "dvc-config"
    no_config.mkdir()
    config = {"DVC_GLOBAL_CONFIG_DIR": str(no_config), "DVC_SYSTEM_CONFIG_DIR": str(no_config)}
    first_machine = {**config, "DVC_SITE_CACHE_DIR": str(tmp_path / "site-cache-1")}
    second_machine = {**config, "DVC_SITE_CACHE_DIR": str(tmp_path / "site-cache-2")}

    # 1. the project built with the smoke profile (a copy of the session's build) and committed: its code,
    # params.yaml, dvc.lock, the .gitignore files DVC wrote and the summaries / curves kept in git
    original = copy_workspace(smoke_build.repository, tmp_path / "original")
    commit(original, "The project, built with the smoke profile")
    assert "up to date" in run([*DVC, "status"], original, first_machine)

    # 2. push to a shared folder, commit what the collaborator needs: dvc.lock and the remote
    remote = tmp_path / "dvc-remote"
    run([*DVC, "remote", "add", "-d", "shared", str(remote)], original, first_machine)
    run([*DVC, "push"], original, first_machine)
    assert any(path.is_file() for path in (remote / "files").rglob("*")), "dvc push stored nothing"
    cloud = run([*DVC, "status", "--cloud"], original, first_machine)
    assert "in sync" in cloud, cloud
    # .dvc/config, which names the remote
    commit(original, "Smoke results in the shared remote")
    assert run(["git", "status", "--porcelain"], original) == "", "something the clone needs is not committed"

    # 3. another machine: a fresh clone (no data/, no DVC cache) and `dvc pull`
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(original), str(clone)], tmp_path)
    assert not (clone / "data" / "terrain").exists() and not (clone / ".dvc" / "cache").exists()
    run([*DVC, "pull"], clone, second_machine)

    # 4. the same bytes, and nothing to do
    for name in ("data/terrain/stats.json", "data/roughness/stats.json"):
        assert (clone / name).read_bytes() == (original / name).read_bytes(), name
    for output in OUTPUTS:
        assert tree_digest(clone / output) == tree_digest(original / output), output
    status = run([*DVC, "status"], clone, second_machine)
    assert "up to date" in status, status
    again = run([*DVC, "repro"], clone, second_machine)
    assert "Running stage" not in again, again
    assert "up to date" in again, again
