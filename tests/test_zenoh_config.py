"""``--zenoh-config FILE``: read and merged by agents.transport.zconfig, refused when unreadable,
honoured by a real router (user/password authentication) and passed to every child."""

import json

import pytest
import zenoh

from agents.cli import main
from agents.transport.zconfig import LEASE_MS, client_config, router_config
from swarm_util import (explain, free_port, make_scenario, random_positions, read_summary,
                        start_swarm, stop_process, swarm, write_scenario)


def _write(path, text):
    path.write_text(text)
    return path


def _stop_router(router):
    """End a `swarm router` with Ctrl-C, then SIGTERM, then SIGKILL of its group (:func:`stop_process`)."""
    stop_process(router)


@pytest.mark.parametrize("command", [
    ["run", "fig4a-ellipse-2d-n2", "--no-plots"],
    ["router", "--listen", "tcp/127.0.0.1:9"],
    ["agent", "fig4a-ellipse-2d-n2", "--id", "0", "--run-id", "r", "--connect", "tcp/127.0.0.1:9"],
    ["monitor", "fig4a-ellipse-2d-n2", "--run-id", "r", "--connect", "tcp/127.0.0.1:9"],
])
@pytest.mark.parametrize("content", ["{ mode: [", "{ no_such_key: 1 }", None])
def test_an_unreadable_zenoh_config_is_exit_2_naming_the_flag(command, content, tmp_path, capsys):
    path = tmp_path / "z.json5"
    if content is not None:
        _write(path, content)
    argv = [*command, "--zenoh-config", str(path)]
    if command[0] == "run":
        argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--zenoh-config" in err[0] and str(path) in err[0]
    assert not (tmp_path / "out" / "summary.json").exists()


def test_the_file_is_the_base_and_our_settings_fill_only_its_defaults(tmp_path):
    path = _write(tmp_path / "z.json5", json.dumps({
        "connect": {"endpoints": ["tcp/127.0.0.1:7001"]},
        "transport": {"link": {"tx": {"lease": 5000}}, "auth": {"usrpwd": {"user": "u", "password": "p"}}},
    }))
    conf = client_config("tcp/127.0.0.1:7002", zenoh_config=path)
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7002", "tcp/127.0.0.1:7001"]
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 5000          # the file's
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False       # ours
    assert json.loads(conf.get_json("transport/auth/usrpwd/user")) == "u"
    plain = client_config("tcp/127.0.0.1:7002")
    assert json.loads(plain.get_json("transport/link/tx/lease")) == LEASE_MS
    router = router_config("tcp/127.0.0.1:7003", zenoh_config=path)
    assert json.loads(router.get_json("mode")) == "router"
    assert json.loads(router.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7003"]


@pytest.fixture
def auth_files(tmp_path):
    dictionary = _write(tmp_path / "users.txt", "swarm:right-password\n")

    def usrpwd(password, with_dictionary=False):
        block = {"user": "swarm", "password": password}
        if with_dictionary:
            block["dictionary_file"] = str(dictionary)
        return _write(tmp_path / f"{password}-{with_dictionary}.json5",
                      json.dumps({"transport": {"auth": {"usrpwd": block}}}))

    return usrpwd


def _open(endpoint, zenoh_config, timeout_s):
    try:
        zenoh.open(client_config(endpoint, timeout_s=timeout_s, zenoh_config=zenoh_config)).close()
        return True
    except zenoh.ZError:
        return False


@pytest.mark.slow
def test_a_router_with_password_authentication_admits_only_the_right_password(auth_files, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_swarm("router", "--listen", endpoint, "--zenoh-config", auth_files("right-password", True))
    try:
        assert _open(endpoint, auth_files("right-password"), timeout_s=20.0)   # waits for the router
        assert not _open(endpoint, auth_files("wrong-password"), timeout_s=1.5)
        assert not _open(endpoint, None, timeout_s=1.5)
        # A whole run through that router: the launcher passes the file to every child.
        sc = make_scenario("auth-run", random_positions(3, 3, seed=8), [0.0, 0.0, 0.0],
                           control={"steps": 30}, network={"graph": "cycle", "timeout_s": 10.0, "estimator": "dac"})
        done = swarm("run", write_scenario(sc, tmp_path), "--connect", endpoint, "--out", tmp_path / "out",
                     "--no-plots", "--quiet", "--zenoh-config", auth_files("right-password"))
        assert done.returncode == 0, explain(done, tmp_path / "out")
        assert read_summary(tmp_path / "out")["status"] == "completed"
    finally:
        _stop_router(router)


def test_everything_listens_on_loopback_only_by_default():
    from agents.transport.zconfig import open_router

    session, endpoint = open_router()
    try:
        assert endpoint.startswith("tcp/127.0.0.1:")
        locators = json.loads(list(session.get(f"@/{session.zid()}/router", timeout=5.0))[0].ok.payload.to_string())
        assert locators["locators"] and all(loc.startswith("tcp/127.0.0.1:") for loc in locators["locators"])
    finally:
        session.close()
    assert json.loads(client_config("tcp/127.0.0.1:7447").get_json("listen/endpoints")) == []


def _certificates(folder):
    """Make a CA and a router certificate for 127.0.0.1 with openssl; return their paths."""
    import subprocess

    def ssl(*args):
        subprocess.run(["openssl", *args], check=True, capture_output=True, cwd=folder, timeout=60)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca-key.pem", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=swarm-test-ca")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "key.pem", "-out", "req.csr", "-subj", "/CN=localhost")
    (folder / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    ssl("x509", "-req", "-in", "req.csr", "-CA", "ca.pem", "-CAkey", "ca-key.pem", "-CAcreateserial",
        "-out", "cert.pem", "-days", "2", "-extfile", "ext.cnf")
    return folder / "ca.pem", folder / "cert.pem", folder / "key.pem"


@pytest.mark.slow
@pytest.mark.skipif(__import__("shutil").which("openssl") is None, reason="needs openssl to make certificates")
def test_a_whole_run_over_tls(tmp_path):
    ca, cert, key = _certificates(tmp_path)
    router_file = _write(tmp_path / "router.json5", json.dumps(
        {"transport": {"link": {"tls": {"listen_certificate": str(cert), "listen_private_key": str(key)}}}}))
    client_file = _write(tmp_path / "client.json5", json.dumps(
        {"transport": {"link": {"tls": {"root_ca_certificate": str(ca)}}}}))
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = start_swarm("router", "--listen", endpoint, "--zenoh-config", router_file)
    try:
        assert _open(endpoint, client_file, timeout_s=20.0)
        assert not _open(endpoint, None, timeout_s=1.5)          # a client that does not trust the CA
        sc = make_scenario("tls-run", random_positions(3, 3, seed=9), [0.0, 0.0, 0.0],
                           control={"steps": 30}, network={"graph": "cycle", "estimator": "flow"})
        done = swarm("run", write_scenario(sc, tmp_path), "--connect", endpoint, "--out", tmp_path / "out",
                     "--no-plots", "--quiet", "--zenoh-config", client_file)
        assert done.returncode == 0, explain(done, tmp_path / "out")
        assert read_summary(tmp_path / "out")["status"] == "completed"
    finally:
        _stop_router(router)
