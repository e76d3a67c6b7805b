"""Faults on the processes engine: which runs survive them, and the hooks of each role.

A run *survives departures* when it has a ``[network]`` and either the estimator
``"flow"`` or a ``[faults]`` table: its agents run :class:`~agents.robust_sensor.RobustSensor`
over a :class:`~agents.robust_link.RobustLink`. A plain ``"dac"`` run without ``[faults]``
assumes a fixed graph, as DESIGN.md specifies it, and fails when an agent leaves.

- Agent: :func:`open_link` and :func:`make_sensor` pick the robust classes;
  :func:`report_failure` sends what the agent has and names a silent neighbour to the
  monitor before it gives up.
- Launcher: :class:`Killer` sends SIGKILL to each agent of ``faults.crashes`` with mode
  "kill" as soon as that agent's telemetry shows the scheduled step reached.
- Monitor: :class:`FaultWatch` records departures (step, detection time), keeps the
  run going while the survivors' graph stays connected, and names a silent agent.

Every session of an agent or the monitor announces a link lease of
:func:`lease_ms`, longer than ``network.timeout_s``: a frozen process (SIGSTOP) keeps
its token and is found by the timeouts as a silent agent; a process that died closes
its sockets and its token disappears within milliseconds.
"""

import os
import signal
import time

import numpy as np

from agents import wire
from consensus.faults import survivor_components

__all__ = ["EXIT_LEFT", "FaultWatch", "Isolated", "Killer", "ScheduledExit", "lease_ms", "make_sensor",
           "monitor_timeout", "open_link", "report_failure", "report_silence", "survives_departures"]

#: Exit code of an agent that left the run as ``faults.crashes`` (mode "exit") asked.
EXIT_LEFT = 3


class ScheduledExit(RuntimeError):
    """``faults.crashes`` asks this sensor to leave the run now (mode "exit")."""


class Isolated(RuntimeError):
    """Every neighbour of this sensor left while other sensors live."""


def survives_departures(scenario):
    """Return True when the agents of ``scenario`` run the fault-surviving loop."""
    if scenario.all_to_all:
        return False
    return scenario["network"]["estimator"] == "flow" or "faults" in scenario.resolved


def lease_ms(scenario):
    """Return the link lease of an agent's or the monitor's session, in ms (> timeout_s)."""
    return int(1000 * (2.0 * scenario.timeout_s + 1.0))


def monitor_timeout(scenario):
    """Return the monitor's silence bound: a little over ``timeout_s``, so the agents that
    wait for a silent neighbour report it first (and the run fails naming it)."""
    return scenario.timeout_s + max(1.0, 0.5 * scenario.timeout_s)


# -- agent ----------------------------------------------------------------------------
def open_link(session, keys, scenario, i, neighbours, degree, shape):
    """Return the SensorLink of sensor ``i``: a RobustLink when the run survives departures."""
    from agents.transport import SensorLink

    if not survives_departures(scenario):
        return SensorLink(session, keys, i, scenario.n, neighbours, degree, shape, scenario.timeout_s)
    from agents.robust_link import RobustLink

    faults = scenario.resolved.get("faults", {})
    return RobustLink(session, keys, i, scenario.n, neighbours, degree, shape, scenario.timeout_s,
                      flow=scenario["network"]["estimator"] == "flow", loss=faults.get("loss", 0.0),
                      delay_s=faults.get("delay_s", 0.0), seed=scenario.seed)


def make_sensor(scenario, i, link, heard_degrees):
    """Return the Sensor that runs sensor ``i`` over ``link``."""
    if survives_departures(scenario):
        from agents.robust_sensor import RobustSensor

        return RobustSensor(scenario, i, link, heard_degrees)
    from agents.agent import Sensor

    return Sensor(scenario, i, link, heard_degrees)


def report_failure(link, exc):
    """Before an agent gives up: send its queued telemetry and, after a timed-out wait, a SILENT
    report naming the neighbour it waited for (best effort, never raises)."""
    try:
        link.flush()
    except Exception:  # noqa: BLE001 - the session may be going down
        return
    from agents.transport import WaitTimeout

    if isinstance(exc, WaitTimeout):
        report_silence(link, exc)


def report_silence(link, exc):
    """Tell the monitor which neighbour a timed-out wait was for (best effort, never raises)."""
    neighbour = getattr(exc, "neighbour", None)
    if neighbour is None and hasattr(link, "departures"):
        return  # a RobustLink names the neighbour itself; anything else is not a silence
    if neighbour is None:
        key = link.watchdog.waiting_key or ""
        parts = key.split("/")
        if len(parts) < 2 or not parts[-2].isdigit() or parts[-1] != "state":
            return
        neighbour = int(parts[-2])
    step, rnd = getattr(exc, "step", -1), getattr(exc, "round", -1)
    try:
        link._telemetry.put(wire.encode(wire.SILENT, link.run, link.i, step, rnd, link.degree,
                                        [float(neighbour)]))
    except Exception:  # noqa: BLE001 - the session may be going down
        pass


# -- launcher -------------------------------------------------------------------------
class Killer:
    """SIGKILL each scheduled victim once its telemetry shows the scheduled step.

    Parameters
    ----------
    session : zenoh.Session
        The launcher's session.
    keys : agents.wire.Keys
    scenario : scenarios.Scenario
    pid_of : callable int -> int or None
        The process id of agent ``i`` (None if it is not running).
    """

    def __init__(self, session, keys, scenario, pid_of):
        crashes = scenario.resolved.get("faults", {}).get("crashes", ())
        self._at = {c["agent"]: c["step"] for c in crashes if c["mode"] == "kill"}
        self._run, self._pid_of = keys.run, pid_of
        #: Agent -> (wall time of the SIGKILL, the step its telemetry had reached).
        self.killed = {}
        self._subs = [session.declare_subscriber(keys.telemetry(i), self._on_telemetry) for i in self._at]

    def _on_telemetry(self, sample):
        # A zenoh callback: os.kill is a plain system call, nothing here blocks.
        try:
            msg = wire.decode(sample.payload.to_bytes(), self._run)
        except wire.Dropped:
            return
        i = msg.sender
        if msg.kind != wire.TELEMETRY or i not in self._at or i in self.killed:
            return
        reached = msg.step + msg.round - 1
        pid = self._pid_of(i)
        if reached >= self._at[i] and pid is not None:
            try:
                os.kill(pid, signal.SIGKILL)
                self.killed[i] = (time.time(), reached)
            except ProcessLookupError:
                pass

    def close(self):
        """Undeclare the subscribers."""
        for sub in self._subs:
            sub.undeclare()

    def annotate(self, result):
        """Add the kill times to the result's ``faults`` block (detection time of each)."""
        block = result.extra.get("faults")
        if not block:
            return
        for entry in block["departed"]:
            kill = self.killed.get(entry["agent"])
            if kill is not None:
                entry["killed_at_step"] = kill[1]
                if entry.get("token_lost_at") is not None:
                    entry["detection_s"] = max(entry["token_lost_at"] - kill[0], 0.0)


# -- monitor --------------------------------------------------------------------------
class FaultWatch:
    """The monitor's record of departures and its verdict on each.

    Parameters
    ----------
    scenario : scenarios.Scenario
    """

    def __init__(self, scenario):
        self.n = scenario.n
        self.tolerant = survives_departures(scenario)
        self.graph = None if scenario.all_to_all else scenario.graph()
        from agents.fault_summary import faults_of

        faults = faults_of(scenario)
        self.faults = faults
        self.scheduled = {c["agent"]: c["mode"] for c in faults.get("crashes", ())}
        self.departed = {}
        self._token_lost = {}
        self._heard = {}
        self.timeout_s = scenario.timeout_s
        #: Silent agent -> [(reporter, step, round)], from the SILENT reports.
        self.silences = {}
        self._reporters = set()

    def token_lost(self, i):
        """Note when agent ``i``'s token disappeared (called from a zenoh callback)."""
        self._token_lost.setdefault(i, time.time())

    def heard(self, i):
        """Note that telemetry of agent ``i`` arrived now."""
        self._heard[i] = time.time()

    def depart(self, gone, collector):
        """Record the departure of the agents ``gone``; return why the run fails, or None."""
        step = max(collector.complete, 0)
        if not self.tolerant:
            return f"agents {gone} left the run at step {step}"
        # In the order the tokens went: the first departure that cuts the graph is the cause.
        for i in sorted(gone, key=lambda j: self._token_lost.get(j, float("inf"))):
            last = collector.depart(i)
            lost_at, heard_at = self._token_lost.get(i), self._heard.get(i)
            self.departed[i] = {
                "agent": i, "cause": self.scheduled.get(i, "external"), "last_step": last, "step": last + 1,
                "token_lost_at": lost_at, "detection_s": None,
                "silence_s": None if lost_at is None or heard_at is None else max(lost_at - heard_at, 0.0),
            }
            alive = [j not in self.departed for j in range(self.n)]
            parts = survivor_components(self.graph, alive)
            if not parts:
                return f"every agent left the run (the last: agent {i}, after step {last})"
            if len(parts) > 1:
                return (f"agent {i} left the run after step {last}: the survivors' graph is disconnected "
                        f"into components {parts}")
        collector.update()  # the steps that waited only for the departed are complete now
        return None

    def laggards(self, collector, done):
        """Return ``"; furthest behind: agent(s) [...] at step k"`` (the agents still in the run)."""
        seen = collector.seen
        live = [i for i in range(self.n) if i not in done and i not in self.departed]
        if not live:
            return ""
        last = {i: int(np.flatnonzero(seen[:, i])[-1]) if seen[:, i].any() else -1 for i in live}
        low = min(last.values())
        behind = [i for i in live if last[i] == low]
        return f"; furthest behind: agent{'s' if len(behind) > 1 else ''} {behind} at step {low}"

    def note_silent(self, msg):
        """Record a SILENT report (agent ``msg.sender`` waited in vain); False if malformed."""
        if len(msg.payload) != 1 or not 0 <= msg.payload[0] < self.n or msg.payload[0] != int(msg.payload[0]):
            return False
        self.silences.setdefault(int(msg.payload[0]), []).append((msg.sender, msg.step, msg.round))
        self._reporters.add(msg.sender)
        return True

    def silence_window(self):
        """Return how long to keep collecting SILENT reports after the first one, in s.

        An agent blocked behind a silent neighbour stops sending too, so its own
        neighbours may time out on it; but it started waiting earlier, so its report
        follows within one watchdog tick (see :class:`agents.watchdog.Watchdog`).
        """
        return min(max(self.timeout_s / 4.0, 0.01), 1.0) + 0.3

    def silence_reason(self):
        """Return the failure reason naming the silent agents: reported, not reporting themselves."""
        roots = sorted(j for j in self.silences if j not in self._reporters) or sorted(self.silences)
        parts = []
        for j in roots:
            reporters = sorted({who for who, _, _ in self.silences[j]})
            _, step, rnd = min(self.silences[j], key=lambda r: (r[1], r[2]))
            when = f" for step {step} round {rnd}" if step >= 0 else ""
            parts.append(f"agent {j} is silent: agent{'s' if len(reporters) > 1 else ''} "
                         f"{', '.join(map(str, reporters))} got no message from it{when} "
                         f"within network.timeout_s = {self.timeout_s:g} s")
        return "; ".join(parts)

    def block(self, survivors, dropped):
        """Return the ``faults`` block of summary.json."""
        departed = [dict(self.departed[i]) for i in sorted(self.departed, key=lambda i: self.departed[i]["step"])]
        return {
            "survives_departures": self.tolerant,
            "injected": {k: self.faults.get(k) for k in ("crashes", "stalls", "loss", "delay_s")},
            "departed": departed,
            "survivors": survivors,
            "dropped": dict(dropped),
        }
