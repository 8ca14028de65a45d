"""A real headless Chromium, driven through the DevTools protocol over a pipe, standard library only.

``chromium --remote-debugging-pipe`` reads protocol messages (JSON, each ended by a NUL byte) on
file descriptor 3 and writes its replies and events on descriptor 4: no port, no websocket client,
no browser download (Debian's ``chromium`` package, which ``scripts/setup.sh`` installs). Enough of
the protocol for tests: open a page, evaluate JavaScript, click with the mouse, take a screenshot.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import signal
import tempfile
import time
from pathlib import Path

EXECUTABLES = ("chromium", "chromium-browser")
"""The names Debian (``chromium``) and other distributions give the browser."""


class BrowserError(RuntimeError):
    """The browser failed, answered an error, or did not answer in time; the message says which."""


def find_chromium() -> str | None:
    """The path of the Chromium executable, None when none is installed."""
    for name in EXECUTABLES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """A headless Chromium process (a context manager) and its DevTools connection.

    Args:
        executable: the browser (:func:`find_chromium`).
        width, height: the viewport of pages opened with :meth:`open`, in CSS pixels.
        timeout: seconds to wait for any one reply.
    """

    def __init__(self, executable: str, width: int = 1000, height: int = 600, timeout: float = 60.0):
        self.width, self.height, self.timeout = width, height, timeout
        self.profile = Path(tempfile.mkdtemp(prefix="crl-chromium-"))
        self.log = self.profile / "stderr.txt"
        to_child, self._out = os.pipe()
        self._in, from_child = os.pipe()
        # The child's ends, moved above 9 so that putting them on 3 and 4 cannot overwrite one another.
        ends = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (to_child, from_child)]
        for fd in (to_child, from_child):
            os.close(fd)
        args = [executable, "--headless", "--no-sandbox", "--disable-gpu", "--remote-debugging-pipe",
                f"--user-data-dir={self.profile}", "--no-first-run", "--no-default-browser-check",
                "--disable-extensions", "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio",
                f"--window-size={width},{height}", "about:blank"]
        actions = [(os.POSIX_SPAWN_OPEN, 0, os.devnull, os.O_RDONLY, 0),
                   (os.POSIX_SPAWN_OPEN, 1, os.devnull, os.O_WRONLY, 0),
                   (os.POSIX_SPAWN_OPEN, 2, str(self.log), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644),
                   (os.POSIX_SPAWN_DUP2, ends[0], 3), (os.POSIX_SPAWN_DUP2, ends[1], 4)]
        try:  # its own session: close() can end the browser and every process it started
            self.pid = os.posix_spawn(executable, args, os.environ, file_actions=actions, setsid=True)
        finally:
            for fd in ends:
                os.close(fd)
        self.returncode: int | None = None
        self._buf, self._next_id, self.events = b"", 0, []
        try:
            self.version = self.call("Browser.getVersion")["product"]
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------------------------- protocol
    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float | None = None) -> dict:
        """Send one command (to a page with ``session``) and return its result; events that arrive
        meanwhile are kept in :attr:`events`. BrowserError on an error reply or no reply in time."""
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        data = json.dumps(msg).encode() + b"\0"
        while data:
            data = data[os.write(self._out, data):]
        reply = self._read(lambda m: m.get("id") == msg["id"], timeout, f"the reply to {method}")
        if "error" in reply:
            raise BrowserError(f"{method} failed: {reply['error']}")
        return reply.get("result", {})

    def wait_event(self, method: str, session: str | None = None, timeout: float | None = None) -> dict:
        """The first event ``method`` (of page ``session``) received, waiting for it if need be."""
        def match(m):
            return m.get("method") == method and (session is None or m.get("sessionId") == session)

        for i, m in enumerate(self.events):
            if match(m):
                return self.events.pop(i)
        return self._read(match, timeout, f"the event {method}")

    def _read(self, match, timeout: float | None, what: str) -> dict:
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            while b"\0" in self._buf:
                raw, self._buf = self._buf.split(b"\0", 1)
                m = json.loads(raw)
                if match(m):
                    return m
                if "method" in m:
                    self.events.append(m)
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._in], [], [], left)[0]:
                raise BrowserError(f"no {what} from Chromium within {timeout or self.timeout:.0f} s{self._tail()}")
            chunk = os.read(self._in, 1 << 20)
            if not chunk:
                raise BrowserError(f"Chromium closed the DevTools pipe (exit code {self.poll()}){self._tail()}")
            self._buf += chunk

    def _tail(self) -> str:
        text = self.log.read_text(errors="replace").strip().splitlines()[-5:] if self.log.exists() else []
        return ("; its last messages:\n" + "\n".join(text)) if text else ""

    # -------------------------------------------------------------------------------------- pages
    def open(self, url: str) -> Page:
        """A new tab showing ``url``, returned once its load event fired."""
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        page = Page(self, session)
        page.call("Page.enable")
        page.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False})
        page.call("Page.navigate", {"url": url})
        self.wait_event("Page.loadEventFired", session)
        return page

    def close(self) -> None:
        """Close the browser (killing its process group if it does not exit) and delete its profile."""
        if self.poll() is None:
            try:
                self.call("Browser.close", timeout=10)
            except (BrowserError, OSError):
                pass
            self.wait(10)
        try:  # whatever of its session is left (all of it, if it did not exit)
            os.killpg(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.wait(10)
        for fd in (self._in, self._out):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def poll(self) -> int | None:
        """The browser's exit status, None while it runs."""
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds for the browser to exit; whether it did."""
        deadline = time.monotonic() + timeout
        while self.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        return self.returncode is not None

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Page:
    """One tab of a :class:`Chromium` (its DevTools session)."""

    def __init__(self, browser: Chromium, session: str):
        self.browser, self.session = browser, session

    def call(self, method: str, params: dict | None = None) -> dict:
        """A DevTools command addressed to this page."""
        return self.browser.call(method, params, self.session)

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (JSON-serialisable); BrowserError when
        it throws."""
        out = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True})
        if "exceptionDetails" in out:
            raise BrowserError(f"JavaScript error in {expression[:80]!r}: {out['exceptionDetails']}")
        return out["result"].get("value")

    def click(self, selector: str) -> None:
        """Click the middle of the first element matching the CSS ``selector`` with the left mouse
        button, as a user would (mouse events through the browser's input pipeline)."""
        at = self.evaluate(f"(function () {{ var e = document.querySelector({json.dumps(selector)});"
                           " if (!e) { return null; } e.scrollIntoView({block: 'center'});"
                           " var r = e.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        if at is None:
            raise BrowserError(f"no element matches {selector!r}")
        x, y = at
        self.call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y})
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1})

    def screenshot(self, path: str | Path) -> Path:
        """Save the whole page as a PNG at ``path``; returns it."""
        data = self.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True})["data"]
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path
