"""Atomic outputs: a stage writes into a temporary sibling and renames it into place on success,
so a crash or a failed write never leaves a half-written output behind.

A process killed mid-write (SIGKILL, power loss) cannot clean up: it leaves its staging sibling
`.{name}.tmp-<random suffix>` and, if it died while replacing a folder, the previous one `.{name}.old-PID`.
The next write of the same target removes them before it stages. This assumes one writer per target
at a time (DVC locks the repository while a stage runs; sweep jobs write folders of their own): a
second, concurrent writer of the same target would lose its staging file.

A folder's `.gitignore` is git's, not the writer's: DVC puts one beside the outputs it tracks
(models/seg/<network>/.gitignore lists model.pt), and a rewrite of the folder keeps it."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


# tempfile creates private files (0600) and folders (0700); outputs get the usual modes instead
_FILE_MODE, _DIRECTORY_MODE = 0o666 & ~_umask(), 0o777 & ~_umask()

# The staging folders this process is filling. Each was new and empty when made, so nothing stale is
# inside; writes under them skip the sweep (else writing N images into one folder costs N listings).
_STAGING: set[Path] = set()
KEPT_FILES = (".gitignore",)     # in a folder atomic_directory replaces: kept unless the write makes its own


def _remove_stale_siblings(target: Path) -> None:
    """Remove `.{target.name}.tmp-*` and `.{target.name}.old-*` beside `target`: what a killed write of
    `target` left (one writer per target, see the module's docstring). Best effort: a leftover that
    cannot be removed does not stop the write."""
    if any(parent in _STAGING for parent in target.absolute().parents):
        return
    prefixes = (f".{target.name}.tmp-", f".{target.name}.old-")
    with os.scandir(target.parent) as entries:
        stale = [entry for entry in entries if entry.name.startswith(prefixes)]
    for entry in stale:
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(entry.path)


@contextlib.contextmanager
def atomic_directory(target: str | Path) -> Iterator[Path]:
    """Yield an empty temporary directory next to `target`; on a clean exit it replaces `target`.

    First removes what a killed earlier write of `target` left beside it. On an exception the
    temporary directory is removed and `target` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_siblings(target)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    _STAGING.add(staging.absolute())
    try:
        yield staging
    except OSError as error:      # name the output, not the staging folder (gone) or nothing (disk full)
        shutil.rmtree(staging, ignore_errors=True)
        if error.filename is None:
            error.filename = str(target)
        elif str(error.filename).startswith(str(staging)):
            error.filename = str(target) + str(error.filename)[len(str(staging)):]
        raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    finally:
        _STAGING.discard(staging.absolute())
    previous = target.with_name(f".{target.name}.old-{os.getpid()}")
    try:
        for name in KEPT_FILES:
            if (target / name).is_file() and not (staging / name).exists():
                shutil.copy2(target / name, staging / name)
        os.chmod(staging, _DIRECTORY_MODE)
        if target.exists():
            os.replace(target, previous)     # fails for a mount point (EBUSY): target stays as it was
        try:
            os.replace(staging, target)
        except OSError:
            if previous.exists():
                os.replace(previous, target)
            raise
    except OSError as error:
        shutil.rmtree(staging, ignore_errors=True)
        error.filename = str(target)
        raise
    shutil.rmtree(previous, ignore_errors=True)


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same directory and one rename (after
    removing what a killed earlier write of `path` left beside it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_siblings(path)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    try:
        with os.fdopen(descriptor, "wb") as handle:
            handle.write(data)
        os.chmod(temporary, _FILE_MODE)
        os.replace(temporary, path)
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        if isinstance(error, OSError) and error.filename in (None, temporary):
            error.filename = str(path)     # name the output, not the staging file or nothing (disk full)
        raise


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, payload: object) -> None:
    """Atomic, stable JSON: sorted keys, two-space indent, trailing newline."""
    write_text(path, json.dumps(payload, indent=2, sort_keys=True, allow_nan=False) + "\n")
