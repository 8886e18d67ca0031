"""Headless Chromium for the tests, driven over the DevTools protocol on a pipe.

``--remote-debugging-pipe`` makes Chromium read protocol messages (JSON, each ended by a NUL
byte) from its fd 3 and write its answers and events to fd 4: no port, no websocket client,
nothing but the standard library. Chromium is the Debian package ``chromium``
(``apt-get install chromium``); :func:`find_chromium` says whether it is here.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: runs Chromium with the two fds it is given as its fds 3 and 4
TRAMPOLINE = ("import os, sys; os.dup2(int(sys.argv[1]), 3); os.dup2(int(sys.argv[2]), 4); "
              "os.close(int(sys.argv[1])); os.close(int(sys.argv[2])); os.execv(sys.argv[3], sys.argv[3:])")


def find_chromium() -> str | None:
    return next((path for path in map(shutil.which, NAMES) if path), None)


class Browser:
    """One headless Chromium with one page (a context manager)."""

    def __init__(self, executable: str | None = None, width: int = 1200, height: int = 900):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise RuntimeError(f"no Chromium found (looked for {', '.join(NAMES)})")
        self.size = (width, height)
        self.events: list[dict[str, Any]] = []
        self._answers: queue.Queue = queue.Queue()
        self._next_id = 0

    def __enter__(self) -> Browser:
        self._profile = tempfile.TemporaryDirectory(prefix="chromium-")
        # Chromium's ends of the two pipes, on fds clear of 3 and 4, which a trampoline then
        # puts them on (a shell could not: dash redirects single-digit fds only)
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        ends = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (to_chrome_r, from_chrome_w)]
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        args = ["--headless=new", "--disable-gpu", "--no-sandbox", "--no-first-run", "--no-default-browser-check",
                "--mute-audio", "--remote-debugging-pipe", f"--user-data-dir={self._profile.name}",
                f"--window-size={self.size[0]},{self.size[1]}", "about:blank"]
        self._process = subprocess.Popen(
            [sys.executable, "-c", TRAMPOLINE, *map(str, ends), self.executable, *args],
            pass_fds=ends, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for fd in ends:
            os.close(fd)
        threading.Thread(target=self._read, daemon=True).start()
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Runtime", "Log", "Page"):
            self.call(f"{domain}.enable", session=self.session)
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.call("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        os.close(self._to_chrome)
        self._profile.cleanup()

    def _read(self) -> None:
        buffer = b""
        with os.fdopen(self._from_chrome, "rb", buffering=0) as pipe:
            while chunk := pipe.read(1 << 16):
                buffer += chunk
                *messages, buffer = buffer.split(b"\0")
                for raw in messages:
                    self._answers.put(json.loads(raw))
        self._answers.put(None)

    def call(self, method: str, session: str | None = None, timeout: float = 30, **params) -> dict[str, Any]:
        """Send one command and wait for its answer; events that come meanwhile go to ``events``."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            answer = self._next(deadline, method)
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer.get("result", {})
            self.events.append(answer)

    def _next(self, deadline: float, waiting_for: str) -> dict[str, Any]:
        try:
            answer = self._answers.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            raise TimeoutError(f"Chromium did not answer {waiting_for} in time") from None
        if answer is None:
            raise RuntimeError(f"Chromium exited (code {self._process.poll()}) while waiting for {waiting_for}")
        return answer

    def open(self, url: str, timeout: float = 30) -> None:
        """Load ``url`` in the page and wait for its load event."""
        self.events.clear()
        self.call("Page.navigate", session=self.session, url=url)
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == "Page.loadEventFired" for e in self.events):
            self.events.append(self._next(deadline, "the page's load event"))

    def evaluate(self, expression: str, timeout: float = 30) -> Any:
        """The value of a JavaScript expression in the page (a promise is awaited)."""
        result = self.call("Runtime.evaluate", session=self.session, timeout=timeout, expression=expression,
                           awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"the page's script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def errors(self) -> list[str]:
        """What the page reported as errors since it was opened: exceptions, console.error,
        and the browser's own error log entries (a file that failed to load, for one)."""
        found = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                details = params["exceptionDetails"]
                found.append(details.get("exception", {}).get("description") or details.get("text"))
            elif method == "Runtime.consoleAPICalled" and params.get("type") in {"error", "assert"}:
                found.append(" ".join(str(a.get("value", a.get("description"))) for a in params.get("args", [])))
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                entry = params["entry"]
                found.append(f"{entry.get('text')} {entry.get('url', '')}".strip())
        return found

    def screenshot(self, path: Path, width: int) -> Path:
        """A PNG of the whole page, ``width`` CSS pixels wide."""
        height = self.evaluate("document.documentElement.scrollHeight")
        self.call("Emulation.setDeviceMetricsOverride", session=self.session, width=width, height=height,
                  deviceScaleFactor=1, mobile=False)
        data = self.call("Page.captureScreenshot", session=self.session, format="png",
                         captureBeyondViewport=True)["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)


#: every <video>'s state once it has loaded what it can (its metadata and a first frame), or failed;
#: every <img>'s size once loaded
MEDIA_STATES = """
(async () => {
  const settle = (v) => new Promise((done) => {
    if (v.error || v.readyState >= 2) return done();
    v.addEventListener("loadeddata", done, {once: true});
    v.addEventListener("error", done, {once: true});
    setTimeout(done, 15000);
    v.preload = "auto";
  });
  const videos = [...document.querySelectorAll("video")];
  await Promise.all(videos.map(settle));
  await Promise.all([...document.images].map((i) => i.decode().catch(() => {})));
  return {
    videos: videos.map((v) => ({src: v.getAttribute("src"), readyState: v.readyState, duration: v.duration,
                                width: v.videoWidth, height: v.videoHeight,
                                error: v.error && (v.error.message || String(v.error.code))})),
    images: [...document.images].map((i) => ({src: i.getAttribute("src"), width: i.naturalWidth})),
  };
})()
"""
