"""The live view's web server: the page, its assets and one server-sent event stream.

A Starlette app served by uvicorn on a thread of its own (its own asyncio loop), on a
socket bound to 127.0.0.1 before the run starts (port 0: a free port). Routes:

- ``/``: the page (``static/index.html``); ``/static/...``: its script and style sheet,
  shipped with the package, so the page works offline;
- ``/events``: server-sent events: ``meta`` once, every ``points`` event since the start
  (a page opened late catches up), then the latest ``status`` and each new event as it
  comes; ``end`` when the view closes;
- ``/state``: the same events as one JSON document (for scripts and tests).

The :class:`Hub` holds the events, encoded once; the feed's thread appends, every client's
stream reads. Points are bounded by the model's decimation, status keeps only its latest.
"""

import asyncio
import json
import socket
import threading
import time
from pathlib import Path

__all__ = ["Hub", "WebServer", "bind"]

STATIC = Path(__file__).with_name("static")
#: How often a client's stream looks for new events, in s.
POLL_S = 0.1
#: A comment line this often keeps proxies and browsers from closing an idle stream.
HEARTBEAT_S = 10.0


class Hub:
    """The events of one run, shared by the feed (writer) and the page streams (readers)."""

    def __init__(self):
        self.meta = None
        self.points = []
        self.status = None
        self.status_version = 0
        self.closed = False
        #: Streams open now.
        self.clients = 0
        self._lock = threading.Lock()

    def publish(self, kind, data):
        """Add one event (``meta``, ``points`` or ``status``); encoded here, once."""
        text = json.dumps(data, allow_nan=False, separators=(",", ":"))
        with self._lock:
            if kind == "meta":
                self.meta = text
            elif kind == "points":
                self.points.append(text)
            else:
                self.status = text
                self.status_version += 1

    def close(self):
        """Tell every stream to send ``end`` and finish."""
        self.closed = True

    def snapshot(self):
        """Return every event so far as one dict (the ``/state`` route)."""
        with self._lock:
            return {"meta": None if self.meta is None else json.loads(self.meta),
                    "points": [json.loads(p) for p in self.points],
                    "status": None if self.status is None else json.loads(self.status),
                    "closed": self.closed}

    async def stream(self):
        """Yield the server-sent events of one client until the hub closes."""
        self.clients += 1
        try:
            async for chunk in self._chunks():
                yield chunk
        finally:
            self.clients -= 1

    async def _chunks(self):
        sent_points, sent_status, meta_sent, idle = 0, 0, False, 0.0
        while True:
            chunks = []
            if not meta_sent and self.meta is not None:
                chunks.append(_event("meta", self.meta))
                meta_sent = True
            if meta_sent:
                while sent_points < len(self.points):
                    chunks.append(_event("points", self.points[sent_points]))
                    sent_points += 1
                if self.status_version != sent_status and self.status is not None:
                    sent_status = self.status_version
                    chunks.append(_event("status", self.status))
            if self.closed and (meta_sent or self.meta is None) and sent_points == len(self.points):
                chunks.append(_event("end", "{}"))
            if chunks:
                idle = 0.0
                yield "".join(chunks)
            elif idle >= HEARTBEAT_S:
                idle = 0.0
                yield ": keep-alive\n\n"
            if self.closed and chunks and chunks[-1].startswith("event: end"):
                return
            await asyncio.sleep(POLL_S)
            idle += POLL_S


def _event(kind, text):
    return f"event: {kind}\ndata: {text}\n\n"


def bind(port=0, host="127.0.0.1"):
    """Return a listening TCP socket on ``host:port`` (0: a free port), or raise ValueError."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, int(port)))
    except OSError as exc:
        sock.close()
        raise ValueError(f"--view-port {port}: cannot listen on {host}:{port} ({exc.strerror})") from None
    sock.listen(64)
    sock.setblocking(False)
    return sock


def make_app(hub):
    """Return the Starlette app of ``hub``."""
    from starlette.applications import Starlette
    from starlette.responses import FileResponse, JSONResponse, StreamingResponse
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    async def index(request):
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def events(request):
        headers = {"Cache-Control": "no-store", "X-Accel-Buffering": "no"}
        return StreamingResponse(hub.stream(), media_type="text/event-stream", headers=headers)

    async def state(request):
        return JSONResponse(hub.snapshot())

    return Starlette(routes=[Route("/", index), Route("/events", events), Route("/state", state),
                             Mount("/static", app=StaticFiles(directory=STATIC), name="static")])


class WebServer:
    """uvicorn serving :func:`make_app` on ``sock``, on a daemon thread.

    Parameters
    ----------
    hub : Hub
    sock : socket.socket
        From :func:`bind`.
    """

    def __init__(self, hub, sock):
        import uvicorn

        self.hub, self.sock = hub, sock
        host, port = sock.getsockname()[:2]
        self.url = f"http://{host}:{port}/"
        config = uvicorn.Config(make_app(hub), log_level="warning", access_log=False, log_config=None,
                                lifespan="off", timeout_graceful_shutdown=2)
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [sock]},
                                        name="swarm-view-http", daemon=True)
        self._thread.start()

    def close(self, linger_s=0.5):
        """Let the streams send ``end`` (within ``linger_s``), then stop the server."""
        self.hub.close()
        deadline = time.monotonic() + linger_s
        while self.hub.clients and time.monotonic() < deadline:
            time.sleep(0.02)
        self._server.should_exit = True
        self._thread.join(5.0)
        self.sock.close()
