"""``swarm run --foxglove``: the run's channels served live over the Foxglove WebSocket protocol.

A process of its own (``python -m agents.record.live``, started by :func:`open_foxglove`), as the
live view is (:mod:`agents.view.live`): it follows the run through the router with the live
view's listening client (:class:`agents.view.feed.ZenohFeed`, which never blocks the run and
does not subscribe to the round messages), and :class:`FoxgloveHub` logs each complete step
the feed's model hands over on :class:`agents.record.channels.Channels` of the SDK's server
(``foxglove.start_server``). It prints one JSON line ``{"port": P}`` on stdout once it serves,
then waits on stdin; a line (or end of file) ends it, and it prints its CPU seconds,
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

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "FoxgloveHub", "FoxgloveProcess", "main", "open_foxglove"]

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
#: How long the launcher waits for the server to listen, and for it to end, in s.
START_TIMEOUT_S, CLOSE_TIMEOUT_S = 30.0, 10.0


class FoxgloveHub:
    """A :class:`agents.view.server.Hub` stand-in: the feed's ``points`` as Foxglove messages.

    Parameters
    ----------
    channels : agents.record.channels.Channels
    stage : agents.record.scene.Stage
    scenario : scenarios.Scenario
    """

    def __init__(self, channels, stage, scenario):
        self.channels, self.stage, self.scenario = channels, stage, scenario
        self.law = scenario.law()
        self.target = np.asarray(scenario.target, dtype=float)
        n = scenario.n
        self.edges = [(i, j) for i in range(n) for j in range(i + 1, n)] if scenario.all_to_all else \
            [tuple(int(v) for v in e) for e in _plan_edges(scenario)]
        self.model = None  # set once the feed exists: its collector holds the exact positions
        self.logged = 0

    def publish(self, kind, data):
        """Take one event of the live model (only ``points`` matter here).

        Every step of the event goes on the figures channel; the scene and the frames only of
        its last step (an event comes every :data:`agents.view.feed.TICK_S`: what a panel shows
        is the current step, and building scenes is most of the cost). Nothing is built while no
        client subscribes to any of the channels.
        """
        if kind != "points" or self.model is None or not data["steps"] or not self.channels.has_sinks():
            return  # nothing to do while no client subscribes
        from agents.record.scene import figures

        last = len(data["steps"]) - 1
        for n, (k, err, cons, _) in enumerate(data["steps"]):
            frame = self.frame(k, err, cons)
            if n == last:
                self.channels.log(self.stage, frame)
                self.logged += 1
            else:
                self.channels.figures.log(figures(frame), log_time=frame.log_time)

    def edges_at(self, k):
        """Return the links of step ``k``: the run's fixed graph (every pair for the all-to-all law), or
        a range run's links of that step as the live model has them (:meth:`agents.view.model.LiveModel.edges_at`)."""
        if self.model is not None and self.model.step_links:
            return [tuple(e) for e in self.model.edges_at(k)]
        return self.edges

    def frame(self, k, err, cons):
        """Return the :class:`~agents.record.scene.Frame` of complete step ``k`` (the reported positions)."""
        from agents.record.scene import Frame

        model, sc = self.model, self.scenario
        spec, h = model.spec, float(sc["control"]["step"])
        s = np.array(model.collector.positions[k], dtype=float)
        edges = self.edges_at(k)
        frame = Frame(step=k, t=k * h, positions=s, target=self.target, edges=edges,
                      numbers={"optimality_error": err, "consensus_error": cons,
                               "V_E": float(self.law.potential.value(s)), "edges": len(edges)})
        if spec is not None:
            j = min(k // spec.gradient_steps, spec.steps - 1)
            frame.t = k * spec.dt / spec.gradient_steps
            frame.target = np.asarray(spec.motion.position(j * spec.dt), dtype=float)
            frame.estimate = model.estimates.get(j)
        return frame


def _plan_edges(scenario):
    from agents.plan import plan_run

    return plan_run(scenario).edges()


def serve(scenario, run_id, endpoint, *, host=DEFAULT_HOST, port=DEFAULT_PORT, zenoh_config=None):
    """Start the server and the feed; return ``(server, feed, hub)``."""
    import foxglove

    from agents.record.channels import Channels
    from agents.record.source import stage_of
    from agents.view.feed import ZenohFeed

    context = foxglove.Context()
    server = foxglove.start_server(name=f"swarm {scenario.name}", host=host, port=port, context=context)
    hub = FoxgloveHub(Channels(context), stage_of(scenario), scenario)
    hub.context = context  # the channels close when their context is collected
    try:
        feed = ZenohFeed(scenario, run_id, endpoint, hub, zenoh_config=zenoh_config, meta=False)
    except Exception:
        server.stop()
        raise
    hub.model = feed.model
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
    print(json.dumps({"foxglove_cpu_s": total, "foxglove_follow_cpu_s": total - serving, "steps_logged": hub.logged}),
          flush=True)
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
