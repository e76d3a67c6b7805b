"""A real browser watches a run: swarm run --view, headless Chromium, a killed agent, Ctrl-C.

Skips only where no Chromium is installed (Debian's ``chromium``; ``.ci/run`` installs it), and
fails there instead in CI (``CI=true``).
"""

import io
import os
import re
import signal
import threading
import time

import numpy as np
import pytest

from browser_util import Browser, find_chromium
from conftest import agent_processes
from swarm_util import read_summary, require, start_swarm

pytestmark = pytest.mark.slow  # start-up, a kill and an interrupt: ~15-40 s on 2 busy cores

CHROMIUM = find_chromium()
N = 6
#: A cycle of six on the ellipse with estimator "flow": it survives a killed agent.
SETS = ['network.graph="cycle"', 'network.estimator="flow"', "network.rounds_per_step=2", "control.steps=20000"]


class _Stderr:
    """Collect a process's stderr lines on a thread (so that its pipe never fills)."""

    def __init__(self, proc):
        self.lines, self._thread = [], threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc):
        for line in proc.stderr:
            self.lines.append(line)

    def url(self, proc, timeout_s=90.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and proc.poll() is None:
            for line in self.lines:
                found = re.search(r"live view at (http://127\.0\.0\.1:\d+/)", line)
                if found:
                    return found.group(1)
            time.sleep(0.05)
        raise AssertionError(f"no live view URL on stderr: {''.join(self.lines)[-2000:]}")


def _agent_pid(launcher_pid, i):
    """Return the pid of agent ``i`` of the launcher (its child, or its fork server's)."""
    pid = agent_processes(launcher_pid).get(i)
    if pid is None:
        raise AssertionError(f"agent {i} of launcher {launcher_pid} not found")
    return pid


def _not_blank(png, path):
    """Check a screenshot: a PNG of the window with a real picture in it (kept at ``path``)."""
    from PIL import Image

    path.write_bytes(png)
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    assert pixels.shape[0] >= 600 and pixels.shape[1] >= 1000, pixels.shape
    assert pixels.std() > 15, f"screenshot {path} looks blank (std {pixels.std():.1f})"
    colours = np.unique((pixels // 16).reshape(-1, 3) @ np.array([256.0, 16.0, 1.0]))  # 4 bits a channel
    assert len(colours) > 40, f"screenshot {path} has only {len(colours)} colours"


SENSORS = "document.querySelectorAll('#view-xy circle.sensor').length"
POINTS = "+(document.getElementById('err-swarm') || {dataset: {}}).dataset.points || 0"
COMPLETE = "window.swarmView.status.complete"
EDGES = "document.querySelectorAll('#view-xy .edges line').length"
STATE = "(document.querySelector('tr.agent[data-id=\"{i}\"]') || {{dataset: {{}}}}).dataset.state"


def test_the_page_shows_the_run_live_and_a_departure(tmp_path):
    require(CHROMIUM is not None, "no Chromium installed (apt-get install chromium)")
    out = tmp_path / "out"
    args = ["run", "swarm-ellipse-path-2d", "--view", "--out", out, "--no-plots", "--quiet"]
    for s in SETS:
        args += ["--set", s]
    proc = start_swarm(*args)
    stderr = _Stderr(proc)
    browser = None
    try:
        url = stderr.url(proc)
        browser = Browser(CHROMIUM, width=1400, height=900)
        browser.goto(url)
        assert browser.wait_for(f"{SENSORS} === {N} && {POINTS} > 5 && {EDGES} === {N}", 90.0)
        assert browser.eval("document.getElementById('title').textContent") == "swarm-ellipse-path-2d"
        assert browser.eval("document.body.dataset.phase") in ("running", "stopping")
        assert browser.eval(f"document.querySelectorAll('#err-baseline').length") == 1
        _not_blank(browser.screenshot(), tmp_path / "running.png")

        os.kill(_agent_pid(proc.pid, 2), signal.SIGKILL)
        browser.wait_for(STATE.format(i=2) + " === 'departed'", 60.0)
        # The links of agent 2 are gone; its marker is drawn as departed; the others run on.
        assert browser.wait_for(f"{EDGES} === {N - 2}", 10.0)
        assert browser.eval("document.querySelector('#view-xy circle.sensor[data-id=\"2\"]').classList.contains('departed')")
        assert [browser.eval(STATE.format(i=i)) for i in (0, 1, 3, 4, 5)] == ["running"] * 5
        before = browser.eval(COMPLETE)
        assert browser.wait_for(f"{COMPLETE} > {before}", 30.0)  # the survivors go on
        assert proc.poll() is None, "the run ended when agent 2 was killed"
        _not_blank(browser.screenshot(), tmp_path / "departed.png")

        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(60) == 130
        assert browser.wait_for("window.swarmView.ended && document.body.dataset.phase", 10.0) == "interrupted"
        assert read_summary(out)["status"] == "interrupted"
    except BaseException:
        reason = read_summary(out).get("reason") if (out / "summary.json").exists() else "no summary"
        print(f"run's reason: {reason}\nrun's stderr:\n{''.join(stderr.lines)[-4000:]}")
        raise
    finally:
        if browser is not None:
            browser.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
