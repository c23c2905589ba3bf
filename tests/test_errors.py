"""src/core/errors.py: at every entry point, any failure is one escaped line and exit 1; warnings raised on the
way never stand before it; --debug / TSRE_DEBUG=1 adds the traceback."""

from __future__ import annotations

import warnings

import pytest

from src.core.errors import ArgumentParser, DataError, add_debug_flag, one_line_errors


def failing(error: BaseException, capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as stopped, one_line_errors("demo"):
        warnings.warn("a library's complaint", UserWarning, stacklevel=1)
        raise error
    return stopped.value.code, capsys.readouterr().err


@pytest.mark.parametrize(("error", "line"), [
    (DataError("a\nb.png", "broken"), "error: demo: a\\nb.png: broken"),
    (OSError(28, "No space left on device", "out/x.json"), "error: demo: out/x.json: No space left on device"),
    (RuntimeError("cv2 failed\n  at line 3"), "error: demo: RuntimeError: cv2 failed"),
    (RecursionError("maximum recursion depth exceeded"), "error: demo: input nested too deeply (RecursionError)"),
    (MemoryError(), "error: demo: out of memory"),
], ids=["data", "os", "any-other", "recursion", "memory"])
def test_any_exception_is_one_line_without_the_warnings_before_it(capsys, monkeypatch, error, line):
    monkeypatch.delenv("TSRE_DEBUG", raising=False)
    code, stderr = failing(error, capsys)
    assert code == 1 and stderr == line + "\n"


def test_debugging_adds_the_warnings_and_the_traceback(capsys, monkeypatch):
    monkeypatch.setenv("TSRE_DEBUG", "1")
    code, stderr = failing(ValueError("boom"), capsys)
    lines = stderr.splitlines()
    assert code == 1 and lines[0] == "error: demo: ValueError: boom"
    assert "warning: UserWarning: a library's complaint" in lines[1] and "Traceback" in stderr


def test_after_a_success_the_held_warnings_are_printed_and_an_interrupt_is_one_line(capsys):
    with one_line_errors("demo"):
        warnings.warn("a library's complaint", UserWarning, stacklevel=1)
    assert capsys.readouterr().err == "warning: UserWarning: a library's complaint\n"
    with pytest.raises(SystemExit) as stopped, one_line_errors("demo"):
        raise KeyboardInterrupt
    assert stopped.value.code == 130 and capsys.readouterr().err == "error: demo: interrupted\n"


def test_a_usage_error_is_one_line_with_exit_2(capsys, monkeypatch):
    monkeypatch.setenv("TSRE_DEBUG", "0")
    parser = ArgumentParser(prog="demo")
    parser.add_argument("--count", type=int)
    add_debug_flag(parser)
    with pytest.raises(SystemExit) as stopped:
        parser.parse_args(["--count", "many"])
    assert stopped.value.code == 2
    assert capsys.readouterr().err == "error: demo: argument --count: invalid int value: 'many' (see --help)\n"
    assert parser.parse_args(["--debug"]).debug is True
