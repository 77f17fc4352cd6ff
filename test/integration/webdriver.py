"""A headless Chromium for the tests, driven through chromedriver's W3C WebDriver HTTP
API with the standard library (Debian's chromium and chromium-driver; no selenium)."""
from __future__ import annotations

import base64
import json
import shutil
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

from integration.rosutil import free_port

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


class WebDriverError(RuntimeError):
    pass


class HeadlessChromium:
    """One browser session: ``get``, ``script``, ``screenshot``, ``close``."""

    def __init__(self, width: int = 1400, height: int = 1000, timeout: float = 30.0) -> None:
        for binary in (CHROMIUM, CHROMEDRIVER):
            if not shutil.which(binary):
                raise WebDriverError(f"{binary} is missing: make setup installs chromium and "
                                     "chromium-driver (requirements/apt.txt)")
        self.port = free_port()
        self.driver = subprocess.Popen([CHROMEDRIVER, f"--port={self.port}"],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.base = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + timeout
        while True:
            try:
                if self._call("GET", "/status", timeout=2)["ready"]:
                    break
            except (OSError, WebDriverError):
                pass
            if time.monotonic() > deadline:
                self.driver.kill()
                raise WebDriverError("chromedriver did not come up")
            time.sleep(0.1)
        args = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}", "--hide-scrollbars"]
        session = self._call("POST", "/session", {"capabilities": {"alwaysMatch": {
            "browserName": "chrome", "goog:chromeOptions": {"binary": CHROMIUM, "args": args}}}},
            timeout=timeout)
        self.session = session["sessionId"]

    def _call(self, method: str, path: str, body: dict | None = None, timeout: float = 30.0):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.base + path, data=data, method=method,
                                         headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=timeout) as response:
                return json.loads(response.read())["value"]
        except urllib.error.HTTPError as error:
            raise WebDriverError(f"{method} {path}: {error.code} {error.read()[:500]!r}") from None

    def get(self, url: str) -> None:
        self._call("POST", f"/session/{self.session}/url", {"url": url})

    def script(self, source: str, *args):
        """Run JavaScript in the page (``return ...`` gives the value back)."""
        return self._call("POST", f"/session/{self.session}/execute/sync",
                          {"script": source, "args": list(args)})

    def wait_for(self, source: str, timeout: float, interval: float = 0.1):
        """Poll ``source`` (a JS expression) until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.script(f"return ({source});")
            if value:
                return value
            if time.monotonic() > deadline:
                raise WebDriverError(f"timed out after {timeout} s waiting for {source}")
            time.sleep(interval)

    def screenshot(self, path: Path) -> Path:
        png = base64.b64decode(self._call("GET", f"/session/{self.session}/screenshot"))
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
        return path

    def close(self) -> None:
        try:
            self._call("DELETE", f"/session/{self.session}", timeout=10)
        except (OSError, WebDriverError):
            pass
        self.driver.terminate()
        try:
            self.driver.wait(5)
        except subprocess.TimeoutExpired:
            self.driver.kill()
