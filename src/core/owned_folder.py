"""Output folders that a command replaces, without ever deleting what a user put there.

A command that writes a whole folder (`src.inference --out DIR`, a sweep's results table) records
the names it wrote in a manifest inside it, `.tsre-manifest.json`. A later run may replace a folder
only when every entry in it is one its manifest lists: then the folder is swapped whole, atomically
(src.core.atomic.atomic_directory). A folder with anything else in it (a user's files, another command's
output, a folder written before manifests existed) is refused with one line, before any work, unless
the user forces it; even then only the command's own entries are replaced, file by file, and the
others stay as they were. The staging folder never outlives the command."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from src.core.atomic import atomic_directory, write_json
from src.core.errors import DataError

MANIFEST = ".tsre-manifest.json"
_STAGING_PREFIX = ".tsre-staging-"     # the staging folder of a forced write, inside the target


def recorded_names(target: Path, command: str) -> set[str] | None:
    """The entries of `target` that `command` wrote last time, by its manifest; None without one."""
    try:
        manifest = json.loads((target / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(manifest, dict) or manifest.get("written_by") != command:
        return None
    names = manifest.get("names")
    # only plain entry names: a manifest naming "../x" must not make a forced write delete outside the folder
    return {name for name in names if isinstance(name, str) and name not in ("", ".", "..")
            and "/" not in name and "\\" not in name} if isinstance(names, list) else set()


def foreign_entries(target: Path, command: str) -> list[str]:
    """The entries of folder `target` that `command` did not write, by name."""
    own = recorded_names(target, command)
    own = set() if own is None else own | {MANIFEST}
    return sorted(entry.name for entry in target.iterdir()
                  if entry.name not in own and not entry.name.startswith(_STAGING_PREFIX))


def check_replaceable(target: Path, command: str, force_hint: str, force: bool = False) -> list[str]:
    """Refuse (DataError) a `target` that is not a folder, or that holds entries `command` did not
    write, unless `force`; returns those foreign entries (kept by a forced write)."""
    if target.is_symlink() or target.exists() and not target.is_dir():
        raise DataError(target, "exists and is not a folder: choose another output folder")
    if not target.is_dir():
        return []
    foreign = foreign_entries(target, command)
    if foreign and not force:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise DataError(target, f"holds {len(foreign)} entr{'y' if len(foreign) == 1 else 'ies'} {command} did not "
                                f"write ({shown}); choose another output folder, or give {force_hint} to replace "
                                f"only {command}'s own files there")
    return foreign


@contextlib.contextmanager
def owned_folder(target: str | Path, command: str, force_hint: str, force: bool = False) -> Iterator[Path]:
    """Yield an empty staging folder; on a clean exit its entries, and a manifest naming them, become
    `target`'s. Checks `target` first (check_replaceable); on an exception `target` is left as it was."""
    target = Path(target)
    foreign = check_replaceable(target, command, force_hint, force)
    if foreign or target.is_dir() and os.path.ismount(target):
        with _merged_into(target, command) as staging:
            yield staging
        return
    with atomic_directory(target) as staging:
        yield staging
        write_json(staging / MANIFEST, {"written_by": command, "names": sorted(_names(staging))})


def _names(folder: Path) -> list[str]:
    return [entry.name for entry in folder.iterdir() if entry.name != MANIFEST]


@contextlib.contextmanager
def _merged_into(target: Path, command: str) -> Iterator[Path]:
    """A forced write (or into a mount point, which cannot be renamed): stage inside `target`, then move
    each staged entry over its namesake, remove the entries the last run wrote and this one did not,
    and rewrite the manifest. The user's other entries are never touched."""
    for stale in target.glob(f"{_STAGING_PREFIX}*"):      # what a killed forced write left
        shutil.rmtree(stale, ignore_errors=True)
    previous = recorded_names(target, command) or set()
    staging = Path(tempfile.mkdtemp(prefix=_STAGING_PREFIX, dir=target))
    try:
        yield staging
        names = sorted(_names(staging))
        # a kill from here on leaves a manifest that lists every entry this command may have written
        write_json(target / MANIFEST, {"written_by": command, "names": sorted(previous | set(names))})
        for name in names:
            destination = target / name
            if destination.is_dir() and not destination.is_symlink():
                shutil.rmtree(destination)
            os.replace(staging / name, destination)
        for name in previous - set(names):
            path = target / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
        write_json(target / MANIFEST, {"written_by": command, "names": names})
    finally:
        shutil.rmtree(staging, ignore_errors=True)
