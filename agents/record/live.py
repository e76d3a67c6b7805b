"""``swarm run --foxglove``: the run's channels served live over the Foxglove WebSocket protocol.

A process of its own (``python -m agents.record.live``, started by :func:`open_foxglove`), as the
live view is (:mod:`agents.view.live`). It follows one key of the run, ``snapshot``: the
monitor, started with ``--snapshots`` in such a run, publishes there the latest complete step
at most every :data:`agents.monitor.snapshot.PERIOD_S` (the agents' positions and the step's
figures, :mod:`agents.transport.snapshotcodec`), so this process decodes no telemetry and the
router fans the telemetry out to no one more. :class:`SnapshotFeed` reads the key on a thread
(a ring channel: a server that falls behind drops the oldest, never holds up the session);
:class:`FoxgloveHub` logs each snapshot on :class:`agents.record.channels.Channels` of the SDK's
server (``foxglove.start_server``). It prints one JSON line ``{"port": P}`` on stdout once it
serves, then waits on stdin; a line (or end of file) ends it, and it prints its CPU seconds,
``{"foxglove_cpu_s": ..., "foxglove_follow_cpu_s": ...}`` (all of them, and those since it serves).

Usage::

    python -m agents.record.live SCENARIO --run-id R --connect ENDPOINT [--host H] [--port P]
"""

import argparse
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile

import numpy as np

from agents.transport import wire
from agents.transport.listener import Listener

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "FoxgloveHub", "FoxgloveProcess", "SnapshotFeed", "main",
           "open_foxglove"]

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
#: How long the launcher waits for the server to listen, and for it to end, in s.
START_TIMEOUT_S, CLOSE_TIMEOUT_S = 30.0, 10.0
#: How often the feed drains the snapshot key, in s; snapshots it holds between two drains.
POLL_S, RING = 0.05, 64


class FoxgloveHub:
    """The monitor's snapshots as Foxglove messages.

    Parameters
    ----------
    channels : agents.record.channels.Channels
    stage : agents.record.scene.Stage
    scenario : scenarios.Scenario
    """

    def __init__(self, channels, stage, scenario):
        from scenarios.tracking_schema import tracking_spec

        self.channels, self.stage, self.scenario = channels, stage, scenario
        self.spec = tracking_spec(scenario)
        self.target = np.asarray(scenario.target, dtype=float)
        n = scenario.n
        self.edges = [(i, j) for i in range(n) for j in range(i + 1, n)] if scenario.all_to_all else \
            [tuple(int(v) for v in e) for e in _plan_edges(scenario)]
        self.logged = 0
        #: Messages on the snapshot key that were not used, by reason.
        self.drops = dict.fromkeys(wire.DROP_REASONS, 0)

    def take(self, snapshots):
        """Log the snapshots that arrived since the last drain, in order.

        Each goes on the figures channel; the scene and the frames only the last (what a panel
        shows is the current step). Nothing is built while no client subscribes to any channel.
        """
        if not snapshots or not self.channels.has_sinks():
            return
        from agents.record.scene import figures

        for snap in snapshots[:-1]:
            frame = self.frame(snap)
            self.channels.figures.log(figures(frame), log_time=frame.log_time)
        self.channels.log(self.stage, self.frame(snapshots[-1]))
        self.logged += 1

    def frame(self, snap):
        """Return the :class:`~agents.record.scene.Frame` of one :class:`~agents.transport.snapshotcodec.Snapshot`."""
        from agents.record.scene import Frame

        k, sc, spec = snap.step, self.scenario, self.spec
        edges = self.edges if snap.links is None else [tuple(e) for e in snap.links.tolist()]
        numbers = {name: snap.figures[name] for name in ("optimality_error", "consensus_error", "V_E")}
        numbers["edges"] = len(edges)
        if not sc.all_to_all:
            numbers["bytes"] = snap.figures["bytes"]
        frame = Frame(step=k, t=k * float(sc["control"]["step"]), positions=snap.positions, target=self.target,
                      edges=edges, numbers=numbers)
        if spec is not None:
            j = min(k // spec.gradient_steps, spec.steps - 1)
            frame.t = k * spec.dt / spec.gradient_steps
            frame.target = np.asarray(spec.motion.position(j * spec.dt), dtype=float)
            frame.estimate = snap.estimate
        return frame


def _plan_edges(scenario):
    from agents.plan import plan_run

    return plan_run(scenario).edges()


class SnapshotFeed(Listener):
    """Follow the monitor's snapshots of one run and hand them to ``hub``, on a daemon thread.

    It opens its own client session of the run's router, subscribes to ``snapshot`` only (a
    ring channel), declares no token and publishes nothing.
    """

    def __init__(self, scenario, run_id, endpoint, hub, *, zenoh_config=None):
        import zenoh

        super().__init__(scenario, endpoint, "swarm-foxglove-feed", POLL_S, zenoh_config=zenoh_config)
        keys = wire.Keys(run_id)
        self.hub, self.run = hub, keys.run
        self.n, self.d, self.tracking = scenario.n, scenario.dim, hub.spec is not None
        self.links = scenario.links == "range"
        self._sub = self.session.declare_subscriber(keys.snapshot, zenoh.handlers.RingChannel(RING))
        self.subscribers.append(self._sub)
        self.start()

    def _drain(self):
        from agents.transport.snapshotcodec import decode_snapshot

        drops, batch = self.hub.drops, []
        while (sample := self._sub.try_recv()) is not None:
            msg = wire.decode_counted(sample.payload.to_bytes(), self.run, drops)
            if msg is None:
                continue
            try:
                batch.append(decode_snapshot(msg, self.n, self.d, self.tracking, self.links))
            except wire.Dropped as exc:
                drops[exc.reason] += 1
        self.hub.take(batch)


def serve(scenario, run_id, endpoint, *, host=DEFAULT_HOST, port=DEFAULT_PORT, zenoh_config=None):
    """Start the server and the feed; return ``(server, feed, hub)``."""
    import foxglove

    from agents.record.channels import Channels
    from agents.record.source import stage_of

    context = foxglove.Context()
    server = foxglove.start_server(name=f"swarm {scenario.name}", host=host, port=port, context=context)
    hub = FoxgloveHub(Channels(context), stage_of(scenario), scenario)
    hub.context = context  # the channels close when their context is collected
    try:
        feed = SnapshotFeed(scenario, run_id, endpoint, hub, zenoh_config=zenoh_config)
    except Exception:
        server.stop()
        raise
    return server, feed, hub


def main(argv=None):
    """Entry point of ``python -m agents.record.live``; return the exit code."""
    from scenarios import load_scenario

    parser = argparse.ArgumentParser(prog="python -m agents.record.live")
    parser.add_argument("scenario")
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--connect", required=True)
    parser.add_argument("--host", default=DEFAULT_HOST)
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument("--zenoh-config")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher ends it
    try:
        server, feed, hub = serve(load_scenario(args.scenario), args.run_id, args.connect, host=args.host,
                                  port=args.port, zenoh_config=args.zenoh_config)
    except Exception as exc:  # noqa: BLE001 - a taken port, a bad host: one line for the launcher
        print(json.dumps({"error": f"{type(exc).__name__}: {exc}"}), flush=True)
        return 1
    serving = _cpu_s()
    print(json.dumps({"port": server.port}), flush=True)
    sys.stdin.readline()
    feed.close()
    server.stop()
    total = _cpu_s()
    print(json.dumps({"foxglove_cpu_s": total, "foxglove_follow_cpu_s": total - serving, "steps_logged": hub.logged,
                      "dropped": hub.drops}), flush=True)
    return 0


def _cpu_s():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


class FoxgloveProcess:
    """The launcher's handle on the server process; ``url`` is ``ws://host:port``."""

    def __init__(self, proc, url, scenario_file):
        self.proc, self.url, self._scenario_file = proc, url, scenario_file

    def close(self, result=None):
        """End the server; add ``foxglove_cpu_s`` and ``foxglove_follow_cpu_s`` to ``result.timing``."""
        info = {}
        try:
            out, _ = self.proc.communicate("end\n", timeout=CLOSE_TIMEOUT_S)
            lines = out.strip().splitlines()
            info = json.loads(lines[-1]) if lines else {}
        except (subprocess.TimeoutExpired, OSError, ValueError):
            self.proc.kill()
            self.proc.wait()
        finally:
            os.unlink(self._scenario_file)
        if result is not None:
            for key in ("foxglove_cpu_s", "foxglove_follow_cpu_s"):
                if key in info:
                    result.timing[key] = info[key]


def open_foxglove(scenario, run_id, endpoint, *, host=DEFAULT_HOST, port=DEFAULT_PORT, zenoh_config=None):
    """Start the live Foxglove server of run ``run_id``; return the :class:`FoxgloveProcess` once it listens.

    Prints ``swarm: Foxglove live at ws://HOST:PORT`` on stderr.

    Raises
    ------
    ValueError
        When the server cannot listen there (a taken port...) or does not start in time.
    """
    from scenarios import dump_toml

    fd, scenario_file = tempfile.mkstemp(prefix=f"swarm-foxglove-{run_id}-", suffix=".toml")
    with os.fdopen(fd, "w") as fh:
        fh.write(dump_toml(scenario.resolved))
    cmd = [sys.executable, "-m", "agents.record.live", scenario_file, "--run-id", run_id, "--connect", endpoint,
           "--host", host, "--port", str(port)]
    if zenoh_config is not None:
        cmd += ["--zenoh-config", os.path.abspath(zenoh_config)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, start_new_session=True)
    line = _first_line(proc)
    try:
        info = json.loads(line) if line else {"error": "it exited"}
    except ValueError:
        info = {"error": line.strip()}
    if "port" not in info:
        proc.kill()
        proc.wait()
        os.unlink(scenario_file)
        raise ValueError(f"--foxglove-port {port}: the Foxglove server cannot listen on {host}: "
                         f"{info.get('error', 'no answer')}")
    live = FoxgloveProcess(proc, f"ws://{host}:{info['port']}", scenario_file)
    print(f"swarm: Foxglove live at {live.url} (open it in Foxglove: Open connection, Foxglove WebSocket)",
          file=sys.stderr, flush=True)
    return live


def _first_line(proc):
    """Return the process's first stdout line, waiting at most :data:`START_TIMEOUT_S`."""
    import selectors

    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(START_TIMEOUT_S):
            return ""
    return proc.stdout.readline()


if __name__ == "__main__":
    sys.exit(main())
