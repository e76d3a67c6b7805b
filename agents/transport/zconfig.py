"""The one place that builds every ``zenoh.Config`` of the product.

Every session has multicast and gossip scouting off (endpoints are always explicit),
a short link lease so that a frozen process is noticed within about a second,
connection retries on (a client started before its router keeps trying for
``timeout_s`` seconds before it gives up) and shared memory off: every message of a run
is small (a round message is 112 bytes in 3D, a telemetry batch about 11 KB), and a
router with shared memory on accepted only about 350 client sessions on a 2-core
machine before new ones failed.

A user's Zenoh configuration file (``--zenoh-config FILE``, JSON5 as zenoh reads it) is
the starting point of every config when given: its settings (TLS, user/password
authentication, buffer sizes...) are kept, the mode is always the caller's, the
endpoints of the flags are added to the file's, and each of the settings above is
applied only where the file leaves zenoh's default.
"""

import json
import re

__all__ = [
    "LEASE_MS",
    "ROUTER_LEASE_MS",
    "check_endpoint",
    "check_zenoh_config",
    "client_config",
    "open_router",
    "peer_config",
    "router_config",
]

#: Link lease: a peer that sends nothing for this long is declared gone.
LEASE_MS = 1000
#: The link lease of a stand-alone router (``swarm router``): a link between two hosts' routers
#: outlives a network partition of up to this long, so a cut is never mistaken for the
#: departure of every agent behind it (a cut longer than ``network.timeout_s`` fails the run
#: cleanly, by the agents' timeouts, first).
ROUTER_LEASE_MS = 60_000
_ENDPOINT = re.compile(r"(tcp|udp|tls|quic|ws|unixsock-stream)/\S+")


def check_endpoint(endpoint, flag="--connect"):
    """Return ``endpoint`` if it looks like ``tcp/HOST:PORT``, else raise ValueError naming ``flag``."""
    if not isinstance(endpoint, str) or not _ENDPOINT.fullmatch(endpoint):
        raise ValueError(f"{flag}: {endpoint!r} is not a Zenoh endpoint such as tcp/127.0.0.1:7447")
    return endpoint


def check_zenoh_config(path, flag="--zenoh-config"):
    """Return the ``zenoh.Config`` read from ``path``, or raise ValueError naming ``flag``."""
    import zenoh

    try:
        return zenoh.Config.from_file(str(path))
    except (zenoh.ZError, OSError, ValueError) as exc:
        detail = re.sub(r" at \S+\.rs:\d+\.?", "", " ".join(str(exc).split()))[:200]
        raise ValueError(f"{flag} {path}: not a readable Zenoh configuration ({detail})") from None


def _base(mode, connect, listen, timeout_s, zenoh_config=None, lease_ms=LEASE_MS):
    import zenoh

    conf = zenoh.Config() if zenoh_config is None else check_zenoh_config(zenoh_config)
    default = zenoh.Config()

    def setdefault(key, value):
        if zenoh_config is None or conf.get_json(key) == default.get_json(key):
            conf.insert_json5(key, value)

    conf.insert_json5("mode", json.dumps(mode))
    for key, ours, flag in (("connect/endpoints", connect, "--connect"), ("listen/endpoints", listen, "--listen")):
        theirs = json.loads(conf.get_json(key)) if zenoh_config is not None else []
        theirs = theirs if isinstance(theirs, list) else []  # a per-mode default is not the file's
        merged = [check_endpoint(e, flag) for e in ours] + [e for e in theirs if e not in ours]
        conf.insert_json5(key, json.dumps(merged))
    setdefault("scouting/multicast/enabled", "false")
    setdefault("scouting/gossip/enabled", "false")
    setdefault("transport/shared_memory/enabled", "false")
    setdefault("transport/link/tx/lease", str(int(lease_ms)))
    setdefault("connect/timeout_ms", str(int(timeout_s * 1000)))
    setdefault("connect/retry", json.dumps(
        {"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}))
    return conf


def client_config(connect, *, timeout_s=10.0, zenoh_config=None, lease_ms=LEASE_MS):
    """Return the config of a client session (an agent or a monitor) of a router.

    Parameters
    ----------
    connect : str or list of str
        Router endpoint(s), e.g. ``"tcp/127.0.0.1:7447"``.
    timeout_s : float
        How long opening the session keeps retrying before it fails.
    zenoh_config : str or Path, optional
        A user's Zenoh configuration file to start from (see the module docstring).
    lease_ms : int
        The link lease this session announces: the router declares it gone (and its
        liveliness tokens with it) after this long without a word from it.
    """
    connect = [connect] if isinstance(connect, str) else list(connect)
    conf = _base("client", connect, [], timeout_s, zenoh_config, lease_ms)
    conf.insert_json5("connect/exit_on_failure", "true")
    return conf


def peer_config(listen, connect, *, timeout_s=10.0, zenoh_config=None):
    """Return the config of a peer that listens on ``listen`` and dials ``connect`` itself."""
    return _base("peer", list(connect), [listen], timeout_s, zenoh_config)


def router_config(listen, *, connect=(), admin=False, zenoh_config=None, lease_ms=LEASE_MS):
    """Return the config of a router listening on ``listen`` and joining the routers ``connect``.

    The admin space is enabled only if asked (to read back a kernel-chosen port).
    ``lease_ms`` is the lease the router announces on its links (how long a client may
    go without hearing from it).
    """
    conf = _base("router", list(connect), [listen], 10.0, zenoh_config, lease_ms)
    conf.insert_json5("connect/timeout_ms", "-1")  # keep trying to join the other routers
    conf.insert_json5("listen/exit_on_failure", "true")
    conf.insert_json5("scouting/delay", "0")  # scouting is off: nothing to wait for on opening
    if admin:
        conf.insert_json5("adminspace/enabled", "true")
    return conf


def open_router(host="127.0.0.1", port=0, *, zenoh_config=None, lease_ms=LEASE_MS):
    """Open a router session on ``tcp/host:port``; return ``(session, endpoint)``.

    With ``port=0`` the kernel picks a free port (never one in use by an outgoing
    connection), read back from the router's own admin space. The launcher's embedded
    router announces the agents' own lease (:attr:`agents.plan.RunPlan.lease_ms`): with
    1 s it kept n links alive with a keep-alive every 250 ms each, work that grew with n
    while the agents were starting.

    Raises
    ------
    RuntimeError
        If the listening port cannot be read back.
    """
    import zenoh

    session = zenoh.open(router_config(f"tcp/{host}:{port}", admin=port == 0, zenoh_config=zenoh_config,
                                       lease_ms=lease_ms))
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
