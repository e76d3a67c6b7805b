"""``swarm run --view`` and ``swarm view``: a live page of a run, served on 127.0.0.1.

:func:`serve` runs a view in this process: the listening Zenoh client
(:class:`~agents.view.feed.ZenohFeed`) and the web server (:class:`~agents.view.server.WebServer`).
:func:`run_view` is ``swarm view``: it serves until the run ends, or until Ctrl-C.

:func:`open_view` is the launcher's: it binds the port itself (so that the URL is known at
once and a taken port is an error before any agent starts) and starts the view as a process
of its own (:mod:`agents.view.child`), handing it the listening socket. The router's process
then runs no view code at all: no thread of the view competes there for the interpreter's lock
or for Zenoh's threads. :meth:`ViewProcess.close` sends the run's status on the child's stdin
and gets back its CPU seconds (``timing.view_cpu_s``).
"""

import json
import os
import subprocess
import sys
import tempfile
import time

from agents.view import require_web

__all__ = ["LiveView", "ViewProcess", "open_view", "run_view", "serve"]

#: How long the launcher waits for the view process to show the end and exit, in s.
CLOSE_TIMEOUT_S = 10.0
#: How long ``swarm view`` waits, once every agent is done, for the monitor's END (the status it writes).
END_WAIT_S = 10.0


class LiveView:
    """A live view served in this process: ``url``; :meth:`close` with the run's end."""

    def __init__(self, feed, server):
        self.feed, self.server, self.url = feed, server, server.url

    def close(self, status=None, reason=""):
        """Show how the run ended (``status``: a RunResult status, or None), then stop serving."""
        self.feed.close(status, reason)
        self.server.close()
        if self.feed.error:
            print(f"swarm: warning: the live view stopped updating ({self.feed.error})", file=sys.stderr)


def serve(scenario, run_id, endpoint, sock, *, zenoh_config=None):
    """Serve the live view of run ``run_id`` on the listening socket ``sock``; return the LiveView."""
    require_web()
    from agents.view.feed import ZenohFeed
    from agents.view.server import Hub, WebServer

    hub = Hub()
    try:
        feed = ZenohFeed(scenario, run_id, endpoint, hub, zenoh_config=zenoh_config)
    except Exception:
        sock.close()
        raise
    return LiveView(feed, WebServer(hub, sock))


class ViewProcess:
    """The launcher's handle on a view running as its own process (:mod:`agents.view.child`)."""

    def __init__(self, proc, url, scenario_file):
        self.proc, self.url, self._scenario_file = proc, url, scenario_file

    def close(self, result=None):
        """Send the run's status, wait for the view to end; add ``view_cpu_s`` to ``result.timing``."""
        end = {"status": None if result is None else result.status, "reason": "" if result is None else result.reason}
        cpu = None
        try:
            out, _ = self.proc.communicate(json.dumps(end) + "\n", timeout=CLOSE_TIMEOUT_S)
            cpu = json.loads(out.strip().splitlines()[-1]).get("view_cpu_s") if out.strip() else None
        except (subprocess.TimeoutExpired, OSError, ValueError):
            self.proc.kill()
            self.proc.wait()
        finally:
            os.unlink(self._scenario_file)
        if result is not None and cpu is not None:
            result.timing["view_cpu_s"] = cpu
        if self.proc.returncode not in (0, None):
            print(f"swarm: warning: the live view exited with code {self.proc.returncode}", file=sys.stderr)


def open_view(scenario, run_id, endpoint, *, port=0, zenoh_config=None, announce=True):
    """Start the live view of run ``run_id`` (through the router at ``endpoint``); return it.

    Parameters
    ----------
    scenario : scenarios.Scenario
    run_id : str
    endpoint : str
    port : int
        The page's port on 127.0.0.1 (0: a free one).
    zenoh_config : str, optional
    announce : bool
        Print ``swarm: live view at URL`` on stderr.

    Returns
    -------
    ViewProcess

    Raises
    ------
    agents.view.ViewUnavailable
        Without the optional packages (``pip install -e ".[view]"``).
    ValueError
        If the port cannot be bound.
    """
    require_web()
    from agents.view.server import bind
    from scenarios import dump_toml

    sock = bind(port)
    host, bound = sock.getsockname()[:2]
    fd, scenario_file = tempfile.mkstemp(prefix=f"swarm-view-{run_id}-", suffix=".toml")
    with os.fdopen(fd, "w") as fh:
        fh.write(dump_toml(scenario.resolved))
    cmd = [sys.executable, "-m", "agents.view.child", scenario_file, "--run-id", run_id, "--connect", endpoint,
           "--fd", str(sock.fileno())]
    if zenoh_config is not None:
        cmd += ["--zenoh-config", os.path.abspath(zenoh_config)]
    try:  # its own session: Ctrl-C on the terminal reaches the launcher, which then ends it
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                pass_fds=(sock.fileno(),), start_new_session=True)
    finally:
        sock.close()  # the child holds it now
    view = ViewProcess(proc, f"http://{host}:{bound}/", scenario_file)
    if announce:
        print(f"swarm: live view at {view.url}", file=sys.stderr, flush=True)
    return view


def run_view(scenario, run_id, connect, *, port=0, zenoh_config=None):
    """Serve the live view of a run through ``connect`` until it ends; return the exit code."""
    import zenoh

    from agents.view.server import bind
    from agents.transport.wire import check_run_id
    from agents.transport.zconfig import check_endpoint

    check_endpoint(connect)
    check_run_id(run_id)
    require_web()
    try:
        view = serve(scenario, run_id, connect, bind(port), zenoh_config=zenoh_config)
    except zenoh.ZError as exc:
        print(f"swarm view: cannot connect to {connect}: {exc}", file=sys.stderr)
        return 1
    print(f"swarm: live view at {view.url}", file=sys.stderr, flush=True)
    try:
        model = view.feed.model
        while not view.feed.ended():
            time.sleep(0.2)
        # Every agent done ("ended"): the monitor's END, with the status, trails their DONE.
        deadline = time.monotonic() + END_WAIT_S
        while model.phase == "ended" and time.monotonic() < deadline:
            time.sleep(0.1)
        print(f"swarm view: the run ended ({model.phase}{': ' + model.reason if model.reason else ''})",
              file=sys.stderr)
    finally:
        view.close()
    return 0
