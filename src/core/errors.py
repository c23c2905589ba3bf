"""The project's own exceptions, and the entry points' rule for every failure: one line on stderr
that names the file or key, exit status 1, nothing else printed before it."""

from __future__ import annotations

import argparse
import os
import sys
import traceback
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

DEBUG_VARIABLE = "TSRE_DEBUG"     # TSRE_DEBUG=1: a failure prints its traceback too


class DataError(Exception):
    """A problem with one input file or dataset root; `reason` is what a skip of it is counted as."""

    def __init__(self, path: str | Path, problem: str, reason: str = "unreadable or invalid file"):
        super().__init__(f"{printable(str(path))}: {problem}")
        self.path = str(path)
        self.problem = problem
        self.reason = reason


class ConfigError(Exception):
    """A missing or out-of-range configuration value."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"config key {key}: {problem}")
        self.key = key
        self.problem = problem


class UsageError(Exception):
    """A command line the program cannot run (Hydra's overrides, a combination of flags): its message
    says what to change."""


def printable(text: str) -> str:
    """`text` with every character that is not printable (a newline, a tab, an escape sequence)
    written as its Python escape, so that a file name can neither break a line nor forge another."""
    return "".join(char if char.isprintable() else repr(char)[1:-1] for char in text)


def describe(error: BaseException) -> str:
    """What went wrong, in one line: the project's errors as they read, an OSError as `<file>: <reason>`,
    anything else as `<Type>: <its first line>`."""
    if isinstance(error, DataError | ConfigError | UsageError):
        return str(error)
    if isinstance(error, OSError) and error.strerror:
        return f"{error.filename}: {error.strerror}" if error.filename else error.strerror
    if isinstance(error, MemoryError):
        return "out of memory"
    if isinstance(error, RecursionError):
        return "input nested too deeply (RecursionError)"
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return f"{type(error).__name__}: {lines[0]}" if lines else type(error).__name__


def debugging() -> bool:
    return os.environ.get(DEBUG_VARIABLE, "") not in ("", "0")


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser, whose usage errors are one line too (`error: <prog>: <what> (see --help)`,
    exit status 2) instead of the usage text and the error."""

    def error(self, message: str):
        print(printable(f"error: {self.prog}: {message} (see --help)"), file=sys.stderr)
        raise SystemExit(2)


class _DebugFlag(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        os.environ[DEBUG_VARIABLE] = "1"
        setattr(namespace, self.dest, True)


def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """`--debug`: on a failure, print the traceback and the library warnings too (as TSRE_DEBUG=1)."""
    parser.add_argument("--debug", action=_DebugFlag, default=False,
                        help=f"on a failure, show the traceback and library warnings (or set {DEBUG_VARIABLE}=1)")


@contextmanager
def one_line_errors(name: str = "") -> Iterator[None]:
    """Inside it, any exception ends the program as one line on stderr, `error: <name>: <what>`, with
    exit status 1 and no traceback (with TSRE_DEBUG=1 or --debug, the traceback follows the line).

    Python warnings raised meanwhile (a library's UserWarning) are held back: after a success they are
    printed, one line each; after a failure only the error line is, unless debugging."""
    prefix = f"error: {name}: " if name else "error: "
    with warnings.catch_warnings(record=True) as held:
        warnings.simplefilter("default")
        try:
            yield
        except SystemExit:
            raise
        except KeyboardInterrupt:
            print(f"{prefix}interrupted", file=sys.stderr, flush=True)
            raise SystemExit(130) from None
        except BaseException as error:
            print(printable(prefix + describe(error)), file=sys.stderr, flush=True)
            if debugging():
                _show(held)
                traceback.print_exception(error, file=sys.stderr)
            raise SystemExit(1) from None
    _show(held)


def _show(held: list[warnings.WarningMessage]) -> None:
    for warning in held:
        print(printable(f"warning: {warning.category.__name__}: {warning.message}"), file=sys.stderr)
