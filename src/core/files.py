"""Reading an input file by path, safely: only a regular file is opened (opening a named pipe blocks
until a writer comes, a device may never end), and only up to a size the caller allows."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from src.core.errors import DataError


def file_kind(mode: int) -> str:
    """What a path that is not a regular file is, from its stat mode: 'a folder', 'a named pipe', ..."""
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    return next((name for is_kind, name in kinds if is_kind(mode)), "a special file")


def check_regular_file(path: str | Path, max_bytes: int | None = None) -> int:
    """The size of `path` in bytes; a DataError unless it is a regular file of at most `max_bytes`
    (missing and unreadable files too)."""
    try:
        status = os.stat(path)
    except OSError as error:
        raise DataError(path, f"cannot read: {error.strerror or error}") from error
    if not stat.S_ISREG(status.st_mode):
        raise DataError(path, f"not a regular file ({file_kind(status.st_mode)})")
    if max_bytes is not None and status.st_size > max_bytes:
        raise DataError(path, f"{status.st_size} bytes, over the limit of {max_bytes} bytes")
    return status.st_size


def read_regular_file(path: str | Path, max_bytes: int | None = None) -> bytes:
    """The bytes of `path`, checked first by check_regular_file."""
    check_regular_file(path, max_bytes)
    try:
        return Path(path).read_bytes()
    except OSError as error:
        raise DataError(path, f"cannot read: {error.strerror or error}") from error
