"""The monitor's record of departures and silences, and its verdict on each.

A run that survives departures (:attr:`agents.plan.RunPlan.survives_departures`) goes on
while the survivors' graph stays connected; any other departure fails it. An agent that
reports a silent neighbour (SILENT) fails the run naming the agent that was silent.
A departed agent whose new process rejoined (REJOINED, :mod:`agents.transport.rejoin`) is in
the run again: its departure moves to the record of past ones, and ``rejoined`` says when.
"""

import time

import numpy as np

from agents.plan import faults_of
from agents.transport.watchdog import tick_s
from consensus.faults.runs import survivor_components

__all__ = ["FaultWatch"]


class FaultWatch:
    """The monitor's record of departures and its verdict on each.

    Parameters
    ----------
    scenario : scenarios.Scenario
    plan : agents.plan.RunPlan
    """

    def __init__(self, scenario, plan):
        self.n = plan.n
        self.tolerant = plan.survives_departures
        #: Range links: a split is decided from the links of each step (:mod:`agents.monitor.range_watch`), not here.
        self.moving_links = plan.moving_links
        self._scenario, self._graph = scenario, None
        faults = faults_of(scenario)
        self.faults = faults
        self.scheduled = {c["agent"]: c["mode"] for c in faults.get("crashes", ())}
        #: Agents out of the run now -> their departure; departures of agents that came back.
        self.departed, self.past = {}, []
        #: One entry per rejoin (summary ``faults.rejoined``); when each departed token came back.
        self.rejoins, self._token_back = [], {}
        self._token_lost = {}
        self._heard = {}
        self.timeout_s = plan.timeout_s
        #: Silent agent -> [(reporter, step, round)], from the SILENT reports.
        self.silences = {}
        self._reporters = set()

    @property
    def graph(self):
        """The communication graph (a ``networkx.Graph``; None for the all-to-all law).

        Built at the first departure: networkx is then not imported at the monitor's start.
        """
        if self._graph is None and not self._scenario.all_to_all:
            self._graph = self._scenario.graph()
        return self._graph

    def token_lost(self, i):
        """Note when agent ``i``'s token disappeared (called from a zenoh callback)."""
        self._token_lost.setdefault(i, time.time())

    def token_back(self, i):
        """Note when a departed agent's token came back: its new process is up (a zenoh callback)."""
        self._token_back.setdefault(i, time.time())

    def rejoined(self, i, step, admitted_at, took_s):
        """Record that departed agent ``i`` is in the run again from ``step`` (REJOINED came at ``admitted_at``).

        ``detection_s`` here: ``took_s``, the new process's own measure from its token's
        declaration to its REJOINED (every neighbour admitted it); the launcher measures from
        the restart instead. ``token_back_at``: when the token's return reached the monitor
        (None if it came after the REJOINED).
        """
        self.past.append(self.departed.pop(i))
        self._token_lost.pop(i, None)
        back = self._token_back.pop(i, None)
        self.rejoins.append({"agent": i, "step": int(step), "token_back_at": back, "admitted_at": admitted_at,
                             "detection_s": float(took_s)})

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
                "token_lost_at": lost_at, "detection_s": None, "never_started": last < 0,
                "silence_s": None if lost_at is None or heard_at is None else max(lost_at - heard_at, 0.0),
            }
            alive = [j not in self.departed for j in range(self.n)]
            if not any(alive):
                return f"every agent left the run (the last: agent {i}, after step {last})"
            if self.moving_links:
                continue
            parts = survivor_components(self.graph, alive)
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
        follows within two watchdog ticks (:func:`agents.transport.watchdog.tick_s`).
        """
        return 2.0 * tick_s(self.timeout_s) + 0.3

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
        departed = sorted([dict(e) for e in (*self.past, *self.departed.values())], key=lambda e: e["step"])
        return {
            "survives_departures": self.tolerant,
            "injected": {k: self.faults.get(k) for k in ("crashes", "stalls", "loss", "delay_s")},
            "departed": departed,
            "rejoined": [dict(e) for e in self.rejoins],
            "survivors": survivors,
            "dropped": dict(dropped),
        }
