"""``swarm router``: a stand-alone Zenoh router for runs that span machines."""

import sys
import time

__all__ = ["run_router"]


def run_router(listen, *, connect=(), ready=None, zenoh_config=None):
    """Run a router listening on ``listen`` until Ctrl-C or SIGTERM; return the exit code.

    Parameters
    ----------
    listen : str
        Endpoint, e.g. ``tcp/0.0.0.0:7447``.
    connect : sequence of str
        Other routers to join (one router per host, all linked).
    ready : callable, optional
        Called with the endpoint once the router listens (tests).
    zenoh_config : str, optional
        A Zenoh configuration file to start from (TLS, authentication...).

    Raises
    ------
    ValueError
        If an endpoint or the configuration file is malformed.
    """
    import zenoh

    from agents.transport.zconfig import ROUTER_LEASE_MS, check_endpoint, router_config

    check_endpoint(listen, "--listen")
    try:
        session = zenoh.open(router_config(listen, connect=connect, zenoh_config=zenoh_config,
                                           lease_ms=ROUTER_LEASE_MS))
    except zenoh.ZError as exc:
        print(f"swarm router: cannot listen on {listen}: {exc}", file=sys.stderr)
        return 1
    joined = f", joined to {', '.join(connect)}" if connect else ""
    print(f"swarm router: listening on {listen}{joined} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    if ready is not None:
        ready(listen)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("swarm router: stopped", file=sys.stderr)
        return 0
    finally:
        session.close()
