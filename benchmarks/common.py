"""What the benchmarks share: their command line (`python -m benchmarks.<name>`, its --out and
--threads options, sizes), where they write (reports/benchmarks/<name>.json in the repository), the
machine a record names, and known failures (a missing input file, a bad setting) as one line."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

import torch

from src.core import paths
from src.core.errors import one_line_errors
from src.inference.timing import default_threads, device_name
from src.params import REPOSITORY
from src.sizes import parse_size

RESULTS = REPOSITORY / paths.BENCHMARKS


def result_file(name: str) -> Path:
    """reports/benchmarks/<name>.json in the repository: where `python -m benchmarks.<name>` writes."""
    return RESULTS / f"{name}.json"


def argument_parser(name: str, doc: str) -> argparse.ArgumentParser:
    """The command line of `python -m benchmarks.<name>`: usage names that command, the description is
    the first line of `doc` (the module's docstring)."""
    return argparse.ArgumentParser(prog=f"python -m benchmarks.{name}", description=doc.splitlines()[0])


def add_out_option(parser: argparse.ArgumentParser, name: str) -> None:
    parser.add_argument("--out", type=Path, default=result_file(name),
                        help=f"the JSON file written (default: {paths.BENCHMARKS / name}.json)")


def add_threads_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--threads", type=int, default=default_threads(),
                        help="threads to run with (default: the cores this process may run on)")


def shown(path: Path) -> str:
    """`path` relative to the repository when inside it, else its name (a record names no machine's folders)."""
    try:
        return path.resolve().relative_to(REPOSITORY.resolve()).as_posix()
    except ValueError:
        return path.name


def machine(threads: int, device: torch.device | None = None) -> dict:
    """What measured a record: the device (the CPU unless given), the torch threads and torch's version."""
    return {"device": device_name(device or torch.device("cpu")), "threads": threads, "torch": torch.__version__}


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """(height, width) of each of the comma-separated "HEIGHTxWIDTH" in `text`; a bad one ends the run
    with parse_size's message."""
    try:
        return [parse_size(size) for size in text.split(",")]
    except argparse.ArgumentTypeError as error:
        raise SystemExit(str(error)) from None


def error_line(error: BaseException, limit: int = 200) -> str:
    """`<Type>: <first line of its message>`, at most `limit` characters: how a record names a failure."""
    return f"{type(error).__name__}: {error}".strip().splitlines()[0][:limit]


def one_line(name: str) -> contextlib.AbstractContextManager[None]:
    """Inside it, a DataError, ConfigError or OSError ends the run as `error: benchmarks.<name>: <what>`
    on stderr, exit status 1, no traceback (src.core.errors.one_line_errors)."""
    return one_line_errors(f"benchmarks.{name}")
