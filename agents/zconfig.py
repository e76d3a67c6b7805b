"""The one place that builds every ``zenoh.Config`` of the product.

Every session has multicast and gossip scouting off (endpoints are always explicit),
a short link lease so that a frozen process is noticed within about a second, and
connection retries on: a client started before its router keeps trying for
``timeout_s`` seconds before it gives up.
"""

import json
import re

__all__ = [
    "LEASE_MS",
    "check_endpoint",
    "client_config",
    "open_router",
    "peer_config",
    "router_config",
]

#: Link lease: a peer that sends nothing for this long is declared gone.
LEASE_MS = 1000
_ENDPOINT = re.compile(r"(tcp|udp|tls|quic|ws|unixsock-stream)/\S+")


def check_endpoint(endpoint, flag="--connect"):
    """Return ``endpoint`` if it looks like ``tcp/HOST:PORT``, else raise ValueError naming ``flag``."""
    if not isinstance(endpoint, str) or not _ENDPOINT.fullmatch(endpoint):
        raise ValueError(f"{flag}: {endpoint!r} is not a Zenoh endpoint such as tcp/127.0.0.1:7447")
    return endpoint


def _base(mode, connect, listen, timeout_s):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps([check_endpoint(e) for e in connect]))
    conf.insert_json5("listen/endpoints", json.dumps([check_endpoint(e, "--listen") for e in listen]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    conf.insert_json5("connect/timeout_ms", str(int(timeout_s * 1000)))
    conf.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}))
    return conf


def client_config(connect, *, timeout_s=10.0):
    """Return the config of a client session (an agent or a monitor) of a router.

    Parameters
    ----------
    connect : str or list of str
        Router endpoint(s), e.g. ``"tcp/127.0.0.1:7447"``.
    timeout_s : float
        How long opening the session keeps retrying before it fails.
    """
    connect = [connect] if isinstance(connect, str) else list(connect)
    conf = _base("client", connect, [], timeout_s)
    conf.insert_json5("connect/exit_on_failure", "true")
    return conf


def peer_config(listen, connect, *, timeout_s=10.0):
    """Return the config of a peer that listens on ``listen`` and dials ``connect`` itself."""
    return _base("peer", list(connect), [listen], timeout_s)


def router_config(listen, *, connect=(), admin=False):
    """Return the config of a router listening on ``listen`` and joining the routers ``connect``.

    The admin space is enabled only if asked (to read back a kernel-chosen port).
    """
    conf = _base("router", list(connect), [listen], 10.0)
    conf.insert_json5("connect/timeout_ms", "-1")  # keep trying to join the other routers
    conf.insert_json5("listen/exit_on_failure", "true")
    if admin:
        conf.insert_json5("adminspace/enabled", "true")
    return conf


def open_router(host="127.0.0.1", port=0):
    """Open a router session on ``tcp/host:port``; return ``(session, endpoint)``.

    With ``port=0`` the kernel picks a free port (never one in use by an outgoing
    connection), read back from the router's own admin space.

    Raises
    ------
    RuntimeError
        If the listening port cannot be read back.
    """
    import zenoh

    session = zenoh.open(router_config(f"tcp/{host}:{port}", admin=port == 0))
    if port:
        return session, f"tcp/{host}:{port}"
    for reply in session.get(f"@/{session.zid()}/router", timeout=5.0):
        if reply.ok is not None:
            locators = json.loads(reply.ok.payload.to_string()).get("locators", [])
            for loc in locators:
                if loc.startswith(f"tcp/{host}:"):
                    return session, loc
    session.close()
    raise RuntimeError("the embedded router's listening port could not be read back")
