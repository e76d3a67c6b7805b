"""The live view's web side without a run: the page, its assets, the event stream, the flags."""

import json
import re
import sys
import urllib.request

import pytest

from agents.cli import main
from agents.view.server import STATIC, Hub, WebServer, bind


def _get(url, timeout=10):
    with urllib.request.urlopen(url, timeout=timeout) as resp:
        return resp.status, resp.headers.get("content-type", ""), resp.read()


@pytest.fixture
def served():
    hub = Hub()
    server = WebServer(hub, bind(0))
    yield hub, server
    server.close(linger_s=0.0)


def test_the_page_and_its_assets_are_served_and_load_nothing_from_elsewhere(served):
    _, server = served
    status, kind, body = _get(server.url)
    assert status == 200 and kind.startswith("text/html")
    page = body.decode()
    assert re.findall(r'(?:src|href)="([^"]+)"', page) == ["/static/view.css", "/static/view.js"]
    for name, mime in (("view.js", "javascript"), ("view.css", "text/css")):
        status, kind, body = _get(server.url + "static/" + name)
        assert status == 200 and mime in kind
        # Offline: the only URL in the assets is the SVG namespace (an identifier, never fetched).
        assert set(re.findall(r"https?://[^\s\"'`)]+", body.decode())) <= {"http://www.w3.org/2000/svg"}
    assert sorted(p.name for p in STATIC.iterdir()) == ["index.html", "view.css", "view.js"]


def _events(text):
    return [(m.group(1), json.loads(m.group(2))) for m in re.finditer(r"event: (\w+)\ndata: (.*)\n\n", text)]


def test_the_stream_replays_points_sends_the_latest_status_and_ends(served):
    hub, server = served
    hub.publish("meta", {"n": 2})
    hub.publish("points", {"steps": [[0]]})
    hub.publish("status", {"phase": "waiting"})
    hub.publish("points", {"steps": [[1]]})
    hub.publish("status", {"phase": "running"})  # only the latest status is kept
    hub.close()
    status, kind, body = _get(server.url + "events")
    assert status == 200 and kind.startswith("text/event-stream")
    assert _events(body.decode()) == [("meta", {"n": 2}), ("points", {"steps": [[0]]}),
                                      ("points", {"steps": [[1]]}), ("status", {"phase": "running"}),
                                      ("end", {})]
    state = json.loads(_get(server.url + "state")[2])
    assert state == {"meta": {"n": 2}, "points": [{"steps": [[0]]}, {"steps": [[1]]}],
                     "status": {"phase": "running"}, "closed": True}


def test_a_taken_port_is_a_one_line_error():
    sock = bind(0)
    try:
        port = sock.getsockname()[1]
        with pytest.raises(ValueError, match=rf"--view-port {port}: cannot listen on 127.0.0.1:{port}"):
            bind(port)
    finally:
        sock.close()


@pytest.mark.parametrize("args, words", [
    (["run", "--view", "--engine", "reference"], "--view: the live view watches the processes engine"),
    (["run", "--view", "--view-port", "70000"], "--view-port 70000: expected a port in 0..65535"),
    (["run", "--view-port", "8000", "--engine", "reference"], "--view-port: only with --view"),
    (["view", "--connect", "nonsense", "--run-id", "r"], "'nonsense' is not a Zenoh endpoint"),
    (["view", "--connect", "tcp/127.0.0.1:7447", "--run-id", "bad id!"], "--run-id: 'bad id!'"),
    (["view", "--run-id", "r"], "the following arguments are required: --connect"),
])
def test_bad_view_flags_are_exit_2(capsys, args, words):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err


def test_without_the_extra_view_says_how_to_install_it(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "uvicorn", None)  # import uvicorn now raises ImportError
    assert main(["run", "--view"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "uvicorn is missing" in err and 'pip install -e ".[view]"' in err
    assert main(["view", "--connect", "tcp/127.0.0.1:7447", "--run-id", "r"]) == 2
    assert 'pip install -e ".[view]"' in capsys.readouterr().err
