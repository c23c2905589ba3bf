"""src/core/atomic.py: the next write of a target removes what a killed write of that same
target left beside it (`.{name}.tmp-*`, `.{name}.old-*`), and nothing else."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from src.core.atomic import atomic_directory, write_bytes, write_json


def _leftovers_of_a_killed_write(parent: Path, name: str) -> list[Path]:
    """What SIGKILL leaves mid-write of `parent/name`: a staging file, a staging folder with a half-written
    file, a previous folder moved aside (by this very pid, as a reused pid would)."""
    parent.mkdir(parents=True, exist_ok=True)
    (parent / f".{name}.tmp-abc123").write_bytes(b"half")
    (parent / f".{name}.tmp-def456" / "sub").mkdir(parents=True)
    (parent / f".{name}.tmp-def456" / "sub" / "part.npz").write_bytes(b"half")
    (parent / f".{name}.old-{os.getpid()}").mkdir()
    (parent / f".{name}.old-{os.getpid()}" / "a.txt").write_text("older\n")
    (parent / f".{name}.old-99999").mkdir()
    return _staging(parent, name)


def _staging(parent: Path, name: str) -> list[Path]:
    return sorted([*parent.glob(f".{name}.tmp-*"), *parent.glob(f".{name}.old-*")])


def _others(parent: Path) -> dict[str, bytes | None]:
    """Siblings of OTHER targets, some of them prefixes or extensions of the name under test."""
    (parent / ".other.tmp-1").write_bytes(b"other")
    (parent / ".out.json.bak").write_bytes(b"not staging")
    (parent / ".out.tmp-1").write_bytes(b"target 'out', not 'out.json'")
    (parent / ".other.old-7").mkdir()
    (parent / "out.json.tmp-1").write_bytes(b"not hidden")
    return {path.name: None if path.is_dir() else path.read_bytes() for path in parent.iterdir()
            if path.name in {".other.tmp-1", ".out.json.bak", ".out.tmp-1", ".other.old-7", "out.json.tmp-1"}}


def _assert_untouched(parent: Path, others: dict[str, bytes | None]) -> None:
    for name, data in others.items():
        path = parent / name
        assert path.exists(), f"{name} (another target's) was removed"
        assert data is None or path.read_bytes() == data


@pytest.mark.parametrize("writer", ["write_bytes", "write_json"])
def test_next_file_write_removes_the_leftovers_of_a_killed_write_of_the_same_file(tmp_path, writer):
    target = tmp_path / "out.json"
    target.write_text('{"previous": true}\n')
    assert len(_leftovers_of_a_killed_write(tmp_path, target.name)) == 4
    others = _others(tmp_path)
    if writer == "write_bytes":
        write_bytes(target, b'{"new": 1}\n')
    else:
        write_json(target, {"new": 1})
    assert target.read_text() == ('{\n  "new": 1\n}\n' if writer == "write_json" else '{"new": 1}\n')
    assert not _staging(tmp_path, target.name), "leftovers of the killed write remain"
    _assert_untouched(tmp_path, others)


def test_next_directory_write_removes_the_leftovers_of_a_killed_write_of_the_same_directory(tmp_path):
    target = tmp_path / "data" / "roughness"
    (target / "train").mkdir(parents=True)
    (target / "train" / "a.npz").write_bytes(b"previous")
    _leftovers_of_a_killed_write(target.parent, target.name)
    others = _others(target.parent)
    with atomic_directory(target) as staging:
        assert not list(target.parent.glob(".roughness.old-*"))
        assert [p.name for p in target.parent.glob(".roughness.tmp-*")] == [staging.name]
        assert (target / "train" / "a.npz").read_bytes() == b"previous", "the previous output must survive staging"
        (staging / "stats.json").write_text("{}\n")
    assert sorted(p.name for p in target.iterdir()) == ["stats.json"]
    assert not _staging(target.parent, target.name)
    _assert_untouched(target.parent, others)


def test_a_failing_write_after_a_killed_one_removes_the_leftovers_and_keeps_the_previous_output(tmp_path):
    directory, file = tmp_path / "evaluation", tmp_path / "timing.json"
    (directory / "confusion.json").parent.mkdir()
    (directory / "confusion.json").write_text("previous\n")
    file.write_text("previous\n")
    for target in (directory, file):
        _leftovers_of_a_killed_write(tmp_path, target.name)
    others = _others(tmp_path)
    with pytest.raises(RuntimeError), atomic_directory(directory) as staging:
        (staging / "confusion.json").write_text("half")
        raise RuntimeError("the stage failed")
    with pytest.raises(TypeError):
        write_bytes(file, "text, not bytes: fails mid-write")
    assert (directory / "confusion.json").read_text() == "previous\n" and file.read_text() == "previous\n"
    assert not _staging(tmp_path, directory.name) and not _staging(tmp_path, file.name)
    _assert_untouched(tmp_path, others)


def test_writes_inside_a_staging_folder_leave_the_outer_leftovers_to_the_outer_write(tmp_path):
    """Files written into a fresh staging folder skip the sweep (nothing stale can be inside it); the
    outer target's own leftovers are still removed when the outer write starts."""
    target = tmp_path / "data" / "terrain"
    _leftovers_of_a_killed_write(target.parent, target.name)
    with atomic_directory(target) as staging:
        for index in range(3):
            write_bytes(staging / "train" / "images" / f"{index}.png", b"png")
        with atomic_directory(staging / "val") as inner:
            write_json(inner / "index.json", [])
    assert sorted(p.relative_to(target).as_posix() for p in target.rglob("*") if p.is_file()) == [
        "train/images/0.png", "train/images/1.png", "train/images/2.png", "val/index.json"]
    assert not _staging(target.parent, target.name) and not list(target.rglob(".*"))


def test_a_folder_that_cannot_be_renamed_keeps_its_content_and_no_staging_is_left(tmp_path, monkeypatch):
    """A mount point cannot be renamed (EBUSY): the swap fails, the target keeps what it held, and the
    full staging folder is removed instead of being left beside it."""
    target = tmp_path / "mounted"
    target.mkdir()
    (target / "old.txt").write_text("old")
    real_replace = os.replace

    def busy(source, destination):
        if Path(source) == target:
            raise OSError(16, "Device or resource busy", str(source))
        real_replace(source, destination)

    monkeypatch.setattr(os, "replace", busy)
    with pytest.raises(OSError, match="busy"), atomic_directory(target) as staging:
        (staging / "new.txt").write_text("new")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["mounted"]
    assert (target / "old.txt").read_text() == "old" and not (target / "new.txt").exists()


def test_a_rewritten_folder_keeps_the_gitignore_dvc_put_there(tmp_path):
    target = tmp_path / "models" / "segnet"
    target.mkdir(parents=True)
    (target / ".gitignore").write_text("/model.pt\n")
    (target / "model.pt").write_bytes(b"old")
    with atomic_directory(target) as staging:
        (staging / "model.pt").write_bytes(b"new")
    assert (target / ".gitignore").read_text() == "/model.pt\n" and (target / "model.pt").read_bytes() == b"new"
    with atomic_directory(target) as staging:           # a write that makes its own keeps that one
        (staging / ".gitignore").write_text("/other\n")
    assert (target / ".gitignore").read_text() == "/other\n" and not (target / "model.pt").exists()
