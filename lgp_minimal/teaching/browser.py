"""Headless Chromium driven over its DevTools protocol: pages read as a reader's browser shows them.

``site-check`` needs what a command-line screenshot cannot give: a phone's 390 px viewport
(Chromium's ``--window-size`` stops at 500 px), every file a page asked for and which of them
failed (fonts that MathJax requests included), and numbers measured in the rendered page. One
:class:`Browser` starts Chromium once with ``--remote-debugging-pipe`` (the protocol's JSON
messages, each ended by a NUL byte, on file descriptors 3 and 4) and with name resolution switched
off, so that nothing can come from the internet; :meth:`Browser.load` opens a page at a viewport
size and returns a :class:`Loaded` page to measure and photograph.
"""
from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path


# true once the page has loaded and MathJax 2 (if the page has it) has typeset everything
SETTLED = ("(function () { if (document.readyState != 'complete') return false;"
           " if (!window.MathJax || !window.MathJax.Hub) return true;"
           " var q = MathJax.Hub.queue; return MathJax.isReady === true && !q.running && !q.pending; })()")


def chromium() -> str | None:
    """The Chromium (or Chrome) executable on the PATH, or None."""
    return next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)


class BrowserError(RuntimeError):
    """Chromium did not answer in time, or answered with an error."""


@dataclass
class Loaded:
    browser: "Browser"
    session: str
    failed: list[str] = field(default_factory=list)      # URLs whose loading failed (404s and refusals)
    session_target: str = ""                              # its tab
    metrics: dict = field(default_factory=dict)           # the viewport it was loaded in

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (JSON-serialisable)."""
        reply = self.browser.call("Runtime.evaluate", {"expression": expression, "returnByValue": True},
                                  self.session)
        if "exceptionDetails" in reply:
            raise BrowserError(f"the page's script failed: {reply['exceptionDetails'].get('text')}")
        return reply["result"].get("value")

    def screenshot(self, path: Path, full_page: bool = True) -> Path:
        """A PNG of the page: the viewport, or with ``full_page`` the whole page (up to 16000 px
        tall), taken in a viewport made that tall and then put back."""
        if full_page:
            height = self.evaluate("Math.min(document.documentElement.scrollHeight, 16000)")
            self.browser.call("Emulation.setDeviceMetricsOverride", {**self.metrics, "height": height}, self.session)
            time.sleep(0.3)
        data = self.browser.call("Page.captureScreenshot", {"format": "png"}, self.session)["data"]
        if full_page:
            self.browser.call("Emulation.setDeviceMetricsOverride", self.metrics, self.session)
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def pdf(self, path: Path) -> Path:
        """The page printed as the browser's print dialog would (A4, backgrounds, the page's own
        print styles), to a PDF file."""
        data = self.browser.call("Page.printToPDF", {"printBackground": True, "paperWidth": 8.27,
                                                     "paperHeight": 11.69, "preferCSSPageSize": False},
                                 self.session, timeout=600)["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def close(self) -> None:
        self.browser.call("Target.closeTarget", {"targetId": self.session_target})



class Browser:
    """One headless Chromium for many pages; use as a context manager."""

    def __init__(self, executable: str, timeout: float = 60):
        self.timeout = timeout
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()

        def fds():                                    # the protocol's pipe on fds 3 (in) and 4 (out)
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

        self.proc = subprocess.Popen(
            [executable, "--headless", "--no-sandbox", "--disable-gpu", "--remote-debugging-pipe",
             "--host-resolver-rules=MAP * ~NOTFOUND", "--hide-scrollbars", "about:blank"],
            pass_fds=(3, 4), preexec_fn=fds,             # kept open after fds() put the pipe there
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._next, self._buffer, self.events = 0, b"", []

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5)
        except (BrowserError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        for fd in (self._to_chrome, self._from_chrome):
            try:
                os.close(fd)
            except OSError:
                pass

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_chrome], [], [], left)[0]:
                raise BrowserError("Chromium did not answer in time")
            chunk = os.read(self._from_chrome, 1 << 20)
            if not chunk:
                raise BrowserError("Chromium closed its protocol pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float | None = None) -> dict:
        """Send one command and return its result; events that arrive meanwhile are kept in
        :attr:`events`."""
        self._next += 1
        message = {"id": self._next, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            self.events.append(reply)

    def _wait_for(self, method: str, session: str, deadline: float) -> None:
        while True:
            if any(e.get("method") == method and e.get("sessionId") == session for e in self.events):
                return
            self.events.append(self._read_message(deadline))

    def load(self, url: str, width: int, height: int, settle: float = 20) -> Loaded:
        """Open ``url`` in a new tab with a ``width`` x ``height`` viewport (a phone's below 600 px),
        wait for its load event and then until MathJax has typeset the page (at most ``settle``
        seconds)."""
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        metrics = {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": width < 600}
        self.call("Emulation.setDeviceMetricsOverride", metrics, session)
        self.call("Network.enable", {}, session)
        self.call("Page.enable", {}, session)
        self.events = []
        self.call("Page.navigate", {"url": url}, session)
        self._wait_for("Page.loadEventFired", session, time.monotonic() + self.timeout)
        end = time.monotonic() + settle
        while time.monotonic() < end:                 # calls keep the late events (requests MathJax makes)
            done = self.call("Runtime.evaluate", {"expression": SETTLED, "returnByValue": True}, session)
            if done.get("result", {}).get("value") is True:
                break
            time.sleep(0.2)
        time.sleep(0.3)
        self.call("Runtime.evaluate", {"expression": "1"}, session)     # and what arrived meanwhile
        requests = {e["params"]["requestId"]: e["params"]["request"]["url"] for e in self.events
                    if e.get("method") == "Network.requestWillBeSent" and e.get("sessionId") == session}
        failed = [requests.get(e["params"]["requestId"], "?") for e in self.events
                  if e.get("method") == "Network.loadingFailed" and e.get("sessionId") == session
                  and not e["params"].get("canceled")]
        page = Loaded(self, session, failed, target, metrics)
        return page
