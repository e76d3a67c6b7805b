"""A headless Chromium driven over the DevTools protocol on a pipe (no extra packages).

Chromium started with ``--remote-debugging-pipe`` reads protocol commands on its fd 3 and
writes answers on its fd 4, each message JSON ended by a NUL byte. :class:`Browser` opens
one page, evaluates JavaScript in it and takes screenshots.
"""

import base64
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time

__all__ = ["Browser", "find_chromium"]


def find_chromium():
    """Return the path of a Chromium (Debian's ``chromium``) or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page; close it with :meth:`close`.

    Parameters
    ----------
    binary : str
    width, height : int
        The window's size in CSS pixels.
    """

    def __init__(self, binary, width=1400, height=900):
        self._profile = tempfile.mkdtemp(prefix="swarm-chromium-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def wire_fds():  # in the child, before exec: the protocol's fds 3 and 4 (kept by pass_fds)
            os.dup2(to_child_r, 3)
            os.dup2(from_child_w, 4)

        args = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--remote-debugging-pipe", "--no-first-run", "--no-default-browser-check",
                f"--user-data-dir={self._profile}", f"--window-size={width},{height}", "about:blank"]
        self.proc = subprocess.Popen(args, preexec_fn=wire_fds, pass_fds=(3, 4),
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        os.close(to_child_r)
        os.close(from_child_w)
        self._next, self._answers, self._cond = 0, {}, threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]

    def _read(self):
        buf = b""
        while True:
            chunk = os.read(self._from_child, 1 << 16)
            if not chunk:
                return
            buf += chunk
            while b"\0" in buf:
                raw, buf = buf.split(b"\0", 1)
                msg = json.loads(raw)
                if "id" in msg:
                    with self._cond:
                        self._answers[msg["id"]] = msg
                        self._cond.notify_all()

    def call(self, method, params=None, *, session=None, timeout_s=30.0):
        """Send one protocol command; return its result (raise RuntimeError on an error)."""
        with self._cond:
            self._next += 1
            ident = self._next
        msg = {"id": ident, "method": method, "params": params or {}}
        if session is not None:
            msg["sessionId"] = session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while ident not in self._answers:
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise RuntimeError(f"chromium: no answer to {method}")
                self._cond.wait(min(left, 0.5))
            answer = self._answers.pop(ident)
        if "error" in answer:
            raise RuntimeError(f"chromium: {method}: {answer['error']}")
        return answer.get("result", {})

    def goto(self, url):
        """Load ``url`` in the page."""
        self.call("Page.enable", session=self.session)
        self.call("Page.navigate", {"url": url}, session=self.session)

    def eval(self, expression):
        """Return the value of a JavaScript expression in the page (JSON-able values)."""
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True},
                           session=self.session)
        if "exceptionDetails" in result:
            raise RuntimeError(f"chromium: {expression}: {result['exceptionDetails'].get('text')}")
        return result["result"].get("value")

    def wait_for(self, expression, timeout_s=30.0, period_s=0.2):
        """Wait until ``expression`` is truthy in the page; return its value (or raise TimeoutError)."""
        deadline = time.monotonic() + timeout_s
        value = None
        while time.monotonic() < deadline:
            try:
                value = self.eval(expression)
            except RuntimeError:
                value = None
            if value:
                return value
            time.sleep(period_s)
        raise TimeoutError(f"the page never showed {expression} (last value {value!r})")

    def screenshot(self):
        """Return a PNG of the page's window, as bytes."""
        data = self.call("Page.captureScreenshot", {"format": "png"}, session=self.session)["data"]
        return base64.b64decode(data)

    def close(self):
        """End the browser and remove its profile."""
        try:
            self.call("Browser.close", timeout_s=5.0)
        except (RuntimeError, OSError):
            pass
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            self.proc.wait()
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)
