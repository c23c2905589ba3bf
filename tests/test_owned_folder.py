"""src/core/owned_folder.py: a command replaces only the folders, and the files, its manifest says it wrote."""

from __future__ import annotations

import json
import os

import pytest

from src.core.errors import DataError
from src.core.owned_folder import MANIFEST, owned_folder


def write(folder, command="demo", force=False, names=("a.txt",)):
    with owned_folder(folder, command, "--force", force) as staging:
        for name in names:
            (staging / name).write_text(name)


def test_a_folder_of_another_command_or_without_a_manifest_is_foreign(tmp_path):
    out = tmp_path / "out"
    write(out, "other")
    with pytest.raises(DataError, match=r"holds 2 entries demo did not write \(\.tsre-manifest\.json, a\.txt\)"):
        write(out, "demo")
    (out / MANIFEST).unlink()
    with pytest.raises(DataError, match="holds 1 entry other did not write"):
        write(out, "other")
    (tmp_path / "file").write_text("x")
    with pytest.raises(DataError, match="exists and is not a folder"):
        write(tmp_path / "file")


def test_a_failing_write_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "out"
    write(out, names=("a.txt", "b.txt"))
    for force in (False, True):
        with pytest.raises(RuntimeError), owned_folder(out, "demo", "--force", force) as staging:
            (staging / "c.txt").write_text("c")
            raise RuntimeError("boom")
        assert sorted(path.name for path in out.iterdir()) == [MANIFEST, "a.txt", "b.txt"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["out"]


def test_a_mount_point_is_written_file_by_file(tmp_path, monkeypatch):
    """A mount point cannot be swapped whole: its entries are replaced one by one, inside it."""
    out = tmp_path / "mounted"
    write(out, names=("a.txt", "b.txt"))
    monkeypatch.setattr(os.path, "ismount", lambda path: str(path) == str(out))
    write(out, names=("b.txt", "c.txt"))
    assert sorted(path.name for path in out.iterdir()) == [MANIFEST, "b.txt", "c.txt"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["mounted"]


def test_a_manifest_naming_paths_outside_the_folder_deletes_nothing_there(tmp_path):
    """Both names point inside tmp_path, relative and absolute: were the guard to regress, only the
    test's own files could go (never a name such as /etc)."""
    out, relative, absolute = tmp_path / "out", tmp_path / "precious.txt", tmp_path / "kept" / "notes.txt"
    relative.write_text("keep me")
    absolute.parent.mkdir()
    absolute.write_text("and me")
    write(out)
    names = ["a.txt", "../precious.txt", str(absolute.parent)]
    (out / MANIFEST).write_text(json.dumps({"written_by": "demo", "names": names}))
    (out / "user.txt").write_text("mine")          # a foreign entry: the forced write goes file by file
    write(out, force=True, names=("b.txt",))
    assert relative.read_text() == "keep me" and absolute.read_text() == "and me"
    assert sorted(path.name for path in out.iterdir()) == [MANIFEST, "b.txt", "user.txt"]
