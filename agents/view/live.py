"""``swarm run --view`` and ``swarm view``: a live page of a run, served on 127.0.0.1.

:func:`open_view` binds the port, opens the listening Zenoh client
(:class:`~agents.view.feed.ZenohFeed`) and starts the web server
(:class:`~agents.view.server.WebServer`); the launcher calls it once the run's router is
open and before any agent starts, and closes it with the run's result. :func:`run_view`
is ``swarm view`` for a run that is already going (or about to): it serves until the run
ends, or until Ctrl-C.
"""

import sys
import time

from agents.view import require_web

__all__ = ["LiveView", "open_view", "run_view"]


class LiveView:
    """A live view being served: ``url``; :meth:`close` with the run's result."""

    def __init__(self, feed, server):
        self.feed, self.server, self.url = feed, server, server.url

    def close(self, result=None):
        """Show how the run ended (``result``: a RunResult, or None), then stop serving."""
        status = None if result is None else result.status
        reason = "" if result is None else result.reason
        self.feed.close(status, reason)
        self.server.close()
        if self.feed.error:
            print(f"swarm: warning: the live view stopped updating ({self.feed.error})", file=sys.stderr)


def open_view(scenario, run_id, endpoint, *, port=0, zenoh_config=None, announce=True):
    """Serve the live view of run ``run_id`` through the router at ``endpoint``; return it.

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

    Raises
    ------
    agents.view.ViewUnavailable
        Without the optional packages (``pip install -e ".[view]"``).
    ValueError
        If the port cannot be bound.
    """
    require_web()
    from agents.view.feed import ZenohFeed
    from agents.view.server import Hub, WebServer, bind

    sock = bind(port)
    hub = Hub()
    try:
        feed = ZenohFeed(scenario, run_id, endpoint, hub, zenoh_config=zenoh_config)
    except Exception:
        sock.close()
        raise
    view = LiveView(feed, WebServer(hub, sock))
    if announce:
        print(f"swarm: live view at {view.url}", file=sys.stderr, flush=True)
    return view


def run_view(scenario, run_id, connect, *, port=0, zenoh_config=None):
    """Serve the live view of a run through ``connect`` until it ends; return the exit code."""
    import zenoh

    from agents.zconfig import check_endpoint

    from agents.wire import check_run_id

    check_endpoint(connect)
    check_run_id(run_id)
    try:
        view = open_view(scenario, run_id, connect, port=port, zenoh_config=zenoh_config)
    except zenoh.ZError as exc:
        print(f"swarm view: cannot connect to {connect}: {exc}", file=sys.stderr)
        return 1
    try:
        while not view.feed.ended():
            time.sleep(0.2)
        time.sleep(1.0)  # the last telemetry and the monitor's END trail the agents' DONE
        print(f"swarm view: the run ended ({view.feed.model.phase})", file=sys.stderr)
    finally:
        view.close()
    return 0
