"""The processes engine: one fresh interpreter per sensor plus the monitor, over Zenoh.

The launcher opens an embedded Zenoh router (a session in router mode) on a free
loopback port (port 0, read back), multicast scouting off, unless ``connect`` names an
existing router. It writes the resolved scenario to a private folder, starts the
monitor with ``subprocess.Popen([sys.executable, "-m", ...])`` and the agents from a
fork server (:mod:`agents.engines.forkserver`: a fresh interpreter that imported the
agent's code and loaded the scenario once; without it, ``SWARM_FORK_SERVER=0``, each
agent is its own ``python -m agents.agent``), every child in its own session (process
group) -- never ``fork`` after zenoh is opened -- shows the monitor's progress on
stderr, and waits. Every child is removed on exit, on failure
and on Ctrl-C (ABORT on ``control``, then SIGTERM, then SIGKILL to each group).

Layout: every agent is a client of the router. Peer-to-peer links that mirror the
graph were measured no faster on a cycle and slower on dense graphs (docs/transport.md,
"Multi-machine runs"), and a router is what runs that span machines need anyway.
"""

import os
import pickle
import secrets
import sys
import tempfile
import time

import zenoh

from agents import timeline
from agents.agent.exits import EXIT_DIVERGED
from agents.engines.children import Children
from agents.engines.forked import fork_server_wanted
from agents.engines.killer import Killer
from agents.engines.progress import ProgressBar, follow_progress
from agents.engines.supervisor import Supervisor
from agents.plan import check_supported, faults_of, plan_run
from agents.results.runresult import RunResult
from agents.transport import wire
from agents.transport.errors import zenoh_message
from agents.transport.zconfig import check_endpoint, client_config, open_router
from consensus.problem.law import history_from_positions
from scenarios import dump_toml

__all__ = ["ABORT_WAIT_S", "check_processes", "new_run_id", "run_processes"]

#: On Ctrl-C: how long the launcher waits for the monitor to write the interrupted results
#: after ABORT, before it removes every child (SIGTERM, then SIGKILL after TERM_GRACE_S).
ABORT_WAIT_S = 5.0


def new_run_id():
    """Return a fresh run id (12 hex digits)."""
    return secrets.token_hex(6)


def run_processes(scenario, *, connect=None, quiet=False, run_id=None, zenoh_config=None, out=None,
                  view_port=None, foxglove=None):
    """Run a scenario on the processes engine; return its :class:`RunResult`.

    Parameters
    ----------
    scenario : scenarios.Scenario
    connect : str, optional
        Endpoint of an existing router; default: an embedded router on 127.0.0.1.
    quiet : bool
        No progress bar (it is off anyway when stderr is not a terminal).
    run_id : str, optional
        Default: a fresh random id.
    zenoh_config : str, optional
        A Zenoh configuration file for the router and every child (TLS, authentication...).
    out : str, optional
        The results folder: the monitor keeps ``timeseries.csv`` and ``status.json`` there
        up to date as steps complete, and writes the whole folder itself if this launcher
        dies (:mod:`agents.results.live`). The caller writes the final folder.
    view_port : int, optional
        Serve the live view (:mod:`agents.view.live`) on this port of 127.0.0.1 (0: a free one).
    foxglove : tuple of (str, int), optional
        Serve the run's channels over the Foxglove WebSocket protocol on this host and port
        (:mod:`agents.record.live`), from the snapshots the monitor then publishes
        (:mod:`agents.monitor.snapshot`).

    Unless ``quiet``, prints ``swarm: run RUN_ID on router ENDPOINT`` on stderr at the start
    (what ``swarm view --run-id`` and an outside subscriber need).

    Raises
    ------
    ScenarioError, ValueError
        For what the processes engine cannot run, before any process is started.
    """
    check_processes(scenario, connect=connect)
    plan = plan_run(scenario)
    run_id = wire.check_run_id(run_id or new_run_id())
    keys = wire.Keys(run_id)
    t0 = time.monotonic()
    try:
        if connect is None:
            session, endpoint = open_router(zenoh_config=zenoh_config, lease_ms=plan.lease_ms)
        else:
            conf = client_config(connect, timeout_s=plan.timeout_s, zenoh_config=zenoh_config)
            session, endpoint = zenoh.open(conf), connect
    except (zenoh.ZError, RuntimeError) as exc:
        where = connect or "an embedded router on 127.0.0.1"
        return _failed(scenario, f"cannot connect to {where}: {zenoh_message(exc)}", t0)
    timeline.mark("launch", t0)
    timeline.mark("router")
    view, live, result = None, None, None
    try:
        if foxglove is not None:  # the Foxglove server: its own process, following the monitor's snapshots
            from agents.record.live import open_foxglove

            live = open_foxglove(scenario, run_id, endpoint, host=foxglove[0], port=foxglove[1],
                                 zenoh_config=zenoh_config)
        if not quiet:  # after what may still refuse the run (a taken port): bad input stays one line
            print(f"swarm: run {run_id} on router {endpoint}", file=sys.stderr, flush=True)
        if view_port is not None:  # the live view: its own process, a listening client of the router
            from agents.view.live import open_view

            view = open_view(scenario, run_id, endpoint, port=view_port, zenoh_config=zenoh_config)
        with tempfile.TemporaryDirectory(prefix=f"swarm-{run_id}-") as tmp:
            result = _launch(scenario, plan, session, keys, endpoint, tmp, t0, quiet, zenoh_config, out,
                             snapshots=live is not None)
        return result
    finally:
        if view is not None:
            view.close(result)
        if live is not None:
            live.close(result)
        session.close()


def check_processes(scenario, *, connect=None):
    """Raise ScenarioError or ValueError for what the processes engine cannot run (nothing started)."""
    check_supported(scenario)
    if connect is not None:
        check_endpoint(connect)


def _launch(scenario, plan, session, keys, endpoint, tmp, t0, quiet, zenoh_config=None, out=None, snapshots=False):
    path = os.path.join(tmp, "scenario.toml")
    with open(path, "w") as fh:
        fh.write(dump_toml(scenario.resolved))
    result_file = os.path.join(tmp, "result.pickle")
    run_id = keys.root.split("/", 1)[1]
    common = ["--run-id", run_id, "--connect", endpoint]
    if zenoh_config is not None:
        common += ["--zenoh-config", os.path.abspath(zenoh_config)]
    bar = ProgressBar(plan.steps, enabled=not quiet and sys.stderr.isatty())
    bar.phase(f"starting {scenario.n} agents")
    with Children(tmp) as children:
        monitor_argv = [sys.executable, "-m", "agents.monitor", path, *common,
                        "--result-file", result_file, "--launched-at", repr(t0), "--launcher-pid", str(os.getpid())]
        if out is not None:
            monitor_argv += ["--out", os.path.abspath(out)]
        if snapshots:  # the live Foxglove server follows the monitor's snapshots
            monitor_argv.append("--snapshots")

        def start_monitor(recover):
            return children.start("monitor", monitor_argv + (["--recover"] if recover else []))

        def start_agent(i, name=None):
            return children.start(name or f"agent {i}", [sys.executable, "-m", "agents.agent", path, "--id", str(i),
                                                          "--quiet", *common])

        restarts = {c["agent"]: c["restart_after_s"] for c in faults_of(scenario)["crashes"] if "restart_after_s" in c}
        supervisor = Supervisor(session, keys, plan, children, start_monitor, restarts, start_agent)
        progress = follow_progress(session, keys, bar, supervisor.on_progress)
        killer = Killer(session, keys, scenario, lambda i: _pid(children, f"agent {i}"))
        try:
            monitor = start_monitor(False)
            _start_agents(children, scenario.n, path, common, run_id, endpoint, zenoh_config)
            timeline.mark("requested")
            failure = supervisor.wait(monitor)
        except KeyboardInterrupt:
            _abort(session, keys)
            children.wait_for(children.procs["monitor"], ABORT_WAIT_S)
            failure = "interrupted by the user"
        finally:
            progress.undeclare()
            killer.close()
            bar.close()
    timeline.write("launcher")
    result = _collect(scenario, result_file, failure, t0, children)
    killer.annotate(result)
    _annotate_restarts(result, supervisor.restarted, children)
    for block in ("transport", "faults"):
        if block in result.extra:
            result.extra[block]["monitor_restarts"] = supervisor.monitor_restarts
    return result


def _start_agents(children, n, path, common, run_id, endpoint, zenoh_config):
    """Start the n agents: forked by the fork server, or (without one) each its own interpreter."""
    server = children.start_fork_server(path) if fork_server_wanted() else None
    for i in range(n):
        if server is not None:
            children.start_forked(f"agent {i}", scenario=path, id=i, run_id=run_id, connect=endpoint,
                                  zenoh_config=None if zenoh_config is None else os.path.abspath(zenoh_config),
                                  fresh=True)  # the run's first process of each id (restarts are not forked)
        else:
            children.start(f"agent {i}", [sys.executable, "-m", "agents.agent", path, "--id", str(i),
                                          "--quiet", *common])


def _annotate_restarts(result, restarted, children):
    """``faults.rejoined[]``: the launcher's restart time, ``detection_s`` from it to the re-admission;
    ``faults.restarts[]``: every restart, with the exit code and last error of one that failed."""
    block = result.extra.get("faults")
    if block is None or not restarted:
        return
    block["restarts"] = []
    for i, when in sorted(restarted.items()):
        proc = children.procs.get(f"agent {i} restarted")
        code = None if proc is None else proc.returncode
        entry = {"agent": i, "restarted_at": when, "exit_code": code}
        if code not in (0, None):
            entry["error"] = children.last_error(f"agent {i} restarted")
        block["restarts"].append(entry)
    for entry in block.get("rejoined", ()):
        when = restarted.get(entry["agent"])
        if when is not None and entry.get("admitted_at") is not None:
            entry["restarted_at"] = when
            entry["detection_s"] = max(entry["admitted_at"] - when, 0.0)


def _pid(children, name):
    proc = children.procs.get(name)
    return None if proc is None or proc.poll() is not None else proc.pid


def _abort(session, keys):
    try:
        session.put(keys.control, wire.encode(wire.ABORT, keys.run, wire.LAUNCHER, -1, -1, 0))
    except Exception:  # noqa: BLE001 - the session may already be closing on Ctrl-C
        pass


def _collect(scenario, result_file, failure, t0, children):
    """Return the monitor's RunResult, or a failed/interrupted one built here."""
    result = None
    if os.path.exists(result_file):
        with open(result_file, "rb") as fh:
            result = pickle.load(fh)
    if result is None:
        result = _failed(scenario, failure or "the monitor wrote no result", t0)
        if failure == "interrupted by the user":
            result.status = "interrupted"
    elif failure == "interrupted by the user":
        result.status, result.reason = "interrupted", failure
    if result.status == "failed":
        detail = children.failures(expected=(0, EXIT_DIVERGED, 130))  # a divergence is in the reason
        if detail:
            result.reason = f"{result.reason}; {detail}"
        result.logs = children.logs()  # the results folder keeps them (logs/)
    result.timing["launch_to_end_s"] = time.monotonic() - t0
    return result


def _failed(scenario, reason, t0):
    """Return a failed RunResult that holds only the initial placement."""
    empty = history_from_positions(scenario.law(), scenario.positions[None, :, :])
    return RunResult(scenario, "processes", empty, empty, "failed", reason,
                     {"wall_s": time.monotonic() - t0, "rounds_per_s": None})
