"""``swarm run --foxglove``: a client speaking the Foxglove WebSocket protocol follows a real processes run.

The client (:mod:`foxglove_util`) is written from the protocol's specification; the scene it
receives is compared, once the run has ended, with the run's own ``trajectory.npz``.
"""

import re

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")

from agents.record.readback import read_messages
from agents.view.folder import load_run
from foxglove_util import first_message
from swarm_util import LOAD_SLACK_S, explain, start_swarm, stop_process


@pytest.mark.slow
def test_live_server_sends_the_current_steps_positions(tmp_path):
    out = tmp_path / "run"
    steps, h = 1500, 0.1
    proc = start_swarm("run", "swarm-star-ellipse-2d-n7", "--set", f"control.steps={steps}", "--out", out,
                       "--no-plots", "--foxglove", "--foxglove-port", "0", "--run-id", "fox-live", "--record")
    try:
        found, named = None, False
        while not (found and named):  # the server's URL, then the run id with the router
            line = proc.stderr.readline()
            assert line, explain(proc)
            found = found or re.search(r"Foxglove live at (ws://127\.0\.0\.1:\d+)", line)
            named = named or line.startswith("swarm: run fox-live on router tcp/127.0.0.1:")
        channel, log_time, scene = first_message(found.group(1), "/swarm/scene",
                                                 lambda t, m: t > 0, timeout_s=60.0 + LOAD_SLACK_S)
        assert channel["schemaName"] == "foxglove.SceneUpdate" and channel["encoding"] == "protobuf"
        code = proc.wait(timeout=300)
        assert code == 0, explain(proc)
    finally:
        stop_process(proc)
    k = round(log_time / (h * 1e9))
    assert 0 < k <= steps and log_time == round(k * h * 1e9)
    sensors = {e.id: e for e in scene.entities}["sensors"]
    got = np.array([[s.pose.position.x, s.pose.position.y] for s in sensors.spheres])
    positions = load_run(out).trajectory()["positions"]
    assert np.array_equal(got, positions[k])  # the exact bits of step k
    # --record on the processes engine: one scene a step, the folder's positions
    recorded = [m for _, _, m in read_messages(out / "run.mcap", topics=["/swarm/scene"])]
    assert len(recorded) == len(positions) == steps + 1
    last = {e.id: e for e in recorded[-1].entities}["sensors"]
    assert np.array_equal([[s.pose.position.x, s.pose.position.y] for s in last.spheres], positions[-1])


@pytest.mark.slow
def test_a_taken_foxglove_port_is_one_line_before_any_agent_starts(tmp_path):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = start_swarm("run", "fig4b-ellipse-2d-n3", "--set", "control.steps=5", "--out", tmp_path / "o",
                           "--no-plots", "--foxglove", "--foxglove-port", port)
        try:
            code = proc.wait(timeout=60 + LOAD_SLACK_S)
        finally:
            stop_process(proc)
        err = proc.stderr.read()
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith(f"swarm: error: --foxglove-port {port}:"), err
    assert not (tmp_path / "o" / "summary.json").exists()


@pytest.mark.slow
def test_the_monitor_publishes_snapshots_only_for_a_run_served_live(tmp_path):
    from agents.transport import wire
    from agents.transport.snapshotcodec import decode_snapshot
    from agents.transport.zconfig import open_router
    from swarm_util import swarm

    router, endpoint = open_router()
    steps, got = 40, {}
    try:
        for served in (False, True):
            run_id = f"snap-{int(served)}"
            sub = router.declare_subscriber(wire.Keys(run_id).snapshot)
            out = tmp_path / run_id
            run = swarm("run", "swarm-star-ellipse-2d-n7", "--set", f"control.steps={steps}", "--connect", endpoint,
                        "--run-id", run_id, "--out", out, "--no-plots",
                        *(["--foxglove", "--foxglove-port", "0"] if served else []), timeout=120 + LOAD_SLACK_S)
            assert run.returncode == 0, explain(run)
            got[served] = [s.payload.to_bytes() for s in iter(sub.try_recv, None)]
            sub.undeclare()
    finally:
        router.close()
    assert got[False] == []  # no snapshot publisher without --foxglove
    assert "snapshot_cpu_s" not in load_run(tmp_path / "snap-0").summary["timing"]
    run = load_run(tmp_path / "snap-1")
    timing = run.summary["timing"]
    assert 0 <= timing["snapshot_cpu_s"] <= timing["monitor_cpu_s"]
    scenario = run.scenario()
    snaps = [decode_snapshot(wire.decode(b, wire.run_hash("snap-1")), scenario.n, scenario.dim, False) for b in got[True]]
    assert snaps and [s.step for s in snaps] == sorted({s.step for s in snaps}) and snaps[-1].step == steps
    positions, series = run.trajectory()["positions"], run.timeseries()
    for snap in snaps:  # the agents' bits, the results folder's figures
        k = snap.step
        assert np.array_equal(snap.positions, positions[k])
        row = list(series["step"]).index(k)
        assert snap.figures["optimality_error"] == pytest.approx(series["optimality_error"][row], rel=1e-9, abs=1e-12)
        assert snap.figures["consensus_error"] == pytest.approx(series["consensus_error"][row], rel=1e-9)
        assert snap.figures["bytes"] == series["bytes"][row]
