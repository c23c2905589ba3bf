"""The report in a real browser: headless Debian Chromium opens a report rendered from the fixtures
and must see no console error, no uncaught exception and no request that is not file: or data:;
every figure must decode; a screenshot is saved (its path is printed).

Chromium is driven through the DevTools protocol over its own pipe (--remote-debugging-pipe: JSON
messages ended by NUL on file descriptors 3 and 4), so the test needs nothing beyond the standard
library: no websocket client, no port to find or to race for. In CI (CI=true) a missing Chromium is a
failure, elsewhere a skip (scripts/setup.sh installs Debian's `chromium` when run as root)."""

from __future__ import annotations

import fcntl
import json
import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from src.core.config import as_params
from src.report import build_report
from tests.report.test_report import GENERATED_AT, write_report_inputs

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio", "--remote-debugging-pipe")
TIMEOUT_S = 30.0
LOCAL_SCHEMES = ("file:", "data:")


def chromium_or_skip() -> Path:
    if CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK):
        return CHROMIUM
    message = (f"{CHROMIUM} not found: install Debian's chromium (apt-get install chromium; scripts/setup.sh "
               "does as root)")
    if os.environ.get("CI", "").lower() not in ("", "0", "false"):
        pytest.fail(message)
    pytest.skip(message)


def high_pipe() -> tuple[int, int]:
    """os.pipe() with both ends at fd 10 or above, so that moving them onto 3 and 4 cannot clash."""
    ends = os.pipe()
    moved = tuple(fcntl.fcntl(end, fcntl.F_DUPFD_CLOEXEC, 10) for end in ends)
    for end in ends:
        os.close(end)
    return moved


class DevTools:
    """One Chromium process and its DevTools pipe; `call` sends a command and returns its result,
    keeping every event that arrives meanwhile in `events`."""

    def __init__(self, executable: Path, profile: Path, log: Path) -> None:
        commands_read, self._commands = high_pipe()   # we write -> Chromium reads on fd 3
        self._replies, replies_write = high_pipe()    # Chromium writes on fd 4 -> we read
        # bash (dash takes one-digit fds only) puts the ends on fds 3 and 4 and execs Chromium; no
        # preexec_fn, which is unsafe in a process with threads (torch has some)
        redirect = f'exec "$0" "$@" 3<&{commands_read} {commands_read}<&- 4>&{replies_write} {replies_write}>&-'
        self._log = log.open("wb")
        self.process = subprocess.Popen(["/bin/bash", "-c", redirect, str(executable), *FLAGS,
                                         f"--user-data-dir={profile}", "about:blank"],
                                        stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
                                        pass_fds=(commands_read, replies_write))
        os.close(commands_read)
        os.close(replies_write)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._replies], [], [], left)[0]:
                raise TimeoutError("no DevTools message from Chromium in time")
            chunk = os.read(self._replies, 1 << 20)
            if not chunk:
                raise EOFError(f"Chromium closed its DevTools pipe (exit code {self.process.poll()}); "
                               f"see {self._log.name}")
            self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._next_id += 1
        command = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            command["sessionId"] = session
        try:
            os.write(self._commands, json.dumps(command).encode() + b"\0")
        except BrokenPipeError:
            raise EOFError(f"Chromium is gone (exit code {self.process.poll()}); see {self._log.name}") from None
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            message = self._message(deadline)
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_for(self, method: str, session: str) -> dict:
        deadline = time.monotonic() + TIMEOUT_S
        for event in self.events:
            if event.get("method") == method and event.get("sessionId") == session:
                return event
        while True:
            event = self._message(deadline)
            self.events.append(event)
            if event.get("method") == method and event.get("sessionId") == session:
                return event

    def open_page(self, url: str) -> str:
        """A new tab with console, log and network events on, navigated to `url` and loaded; its session."""
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Network", "Page"):
            self.call(f"{domain}.enable", session=session)
        self.call("Emulation.setDeviceMetricsOverride", {"width": 1280, "height": 900, "deviceScaleFactor": 1,
                                                         "mobile": False}, session)
        self.call("Page.navigate", {"url": url}, session)
        self.wait_for("Page.loadEventFired", session)
        return session

    def problems(self, session: str) -> tuple[list[str], list[str]]:
        """(console errors and exceptions, requests that are not file: or data:) seen by `session`."""
        errors, external = [], []
        for event in self.events:
            if event.get("sessionId") != session:
                continue
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                errors.append(" ".join(str(arg.get("value", arg.get("description", ""))) for arg in params["args"]))
            elif method == "Runtime.exceptionThrown":
                errors.append(params["exceptionDetails"].get("text", "exception"))
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
                errors.append(f"{params['entry']['source']}: {params['entry']['text']}")
            elif method == "Network.requestWillBeSent":
                url = params["request"]["url"]
                if not url.startswith(LOCAL_SCHEMES):
                    external.append(url)
        return errors, external

    def evaluate(self, expression: str, session: str):
        reply = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session)
        return reply["result"].get("value")

    def screenshot(self, session: str, path: Path) -> Path:
        import base64

        size = self.call("Page.getLayoutMetrics", session=session)["cssContentSize"]
        clip = {"x": 0, "y": 0, "width": size["width"], "height": min(size["height"], 16000), "scale": 1}
        data = self.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True, "clip": clip},
                         session)["data"]
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (OSError, EOFError, TimeoutError, RuntimeError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=10)
        for descriptor in (self._commands, self._replies):
            try:
                os.close(descriptor)
            except OSError:
                pass
        self._log.close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    executable = chromium_or_skip()
    work = tmp_path_factory.mktemp("chromium")
    devtools = DevTools(executable, work / "profile", work / "chromium.log")
    try:
        yield devtools
    finally:
        devtools.close()
        shutil.rmtree(work / "profile", ignore_errors=True)


def test_the_report_opens_cleanly_in_chromium(browser, tmp_path):
    root = tmp_path / "repo"
    write_report_inputs(root)
    params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8"))
    report = root / "reports/index.html"
    html = build_report(root, as_params(params), root / "params.yaml", generated_at=GENERATED_AT)
    report.write_text(html, encoding="utf-8")

    session = browser.open_page(report.as_uri())
    errors, external = browser.problems(session)
    assert errors == [], errors
    assert external == [], external
    page = browser.evaluate("""({
        title: document.title,
        tables: document.querySelectorAll('table[data-table]').length,
        images: document.images.length,
        broken: [...document.images].filter(image => !image.complete || image.naturalWidth === 0).length,
        scripts: document.scripts.length,
        escaped: document.body.textContent.includes("<script>alert('x')</script>.jpg"),
    })""", session)
    assert page["title"].startswith("TSRE report") and page["tables"] >= 12
    assert page["images"] >= 7 and page["broken"] == 0, page      # every data: figure decodes
    assert page["scripts"] == 0 and page["escaped"], page           # the file name is text, not a script
    shot = browser.screenshot(session, tmp_path / "report.png")
    assert shot.stat().st_size > 10_000
    print(f"screenshot: {shot}")


def test_a_missing_chromium_fails_in_ci_and_skips_elsewhere(monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", Path("/nonexistent/chromium"))
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="chromium not found"):
        chromium_or_skip()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception):
        chromium_or_skip()


def test_the_harness_sees_console_errors_and_external_requests(browser, tmp_path):
    """The checks above can fail: a page with a console error, an exception and a remote image."""
    page = tmp_path / "bad.html"
    page.write_text("<!DOCTYPE html><html><head><meta charset='utf-8'><title>bad</title></head><body>"
                    "<img src='http://example.invalid/x.png'><script>console.error('on purpose');"
                    "throw new Error('thrown on purpose');</script></body></html>", encoding="utf-8")
    session = browser.open_page(page.as_uri())
    errors, external = browser.problems(session)
    assert any("on purpose" in error for error in errors), errors
    assert any("thrown on purpose" in error or "Uncaught" in error for error in errors), errors
    assert external == ["http://example.invalid/x.png"]
