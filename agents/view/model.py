"""What the live view knows of a run: the agents' reports turned into the page's events.

:class:`LiveModel` has no Zenoh, no threads and no clock of its own: the feed
(:mod:`agents.view.feed`) hands it the raw samples of the run's keys and calls
:meth:`LiveModel.tick` a few times a second; each tick returns the page's new data:

- ``meta`` (once): the scenario (n, d, target, graph edges, constraint), the all-to-all
  baseline's optimality error and, in tracking runs, the target's true path;
- ``points``: every ``stride``-th complete step since the last tick (``stride`` keeps a
  run to at most :data:`MAX_POINTS` points): positions, optimality and consensus error;
  in tracking runs the fusion's new estimates;
- ``status`` (latest only): the run's phase, every agent's state (waiting, running,
  done, departed, silent), its latest position and step, its drop counters, the edges
  among the sensors still in the run.

Steps complete as the monitor's do (:class:`agents.monitor.collector.Collector`): when every
agent still in the run has reported them. A view that joins a run already going counts the
steps before each agent's first report as reported, without numbers (the page draws from
there on).
"""

import math

import numpy as np

from agents.monitor.collector import Collector
from agents.plan import plan_run
from agents.transport import wire
from agents.transport.departures import GRACE_S
from agents.view.measures import as_list, step_measures
from consensus.problem.bounds import lower_bound
from consensus.problem.law import run_all_to_all
from scenarios.tracking_schema import tracking_spec

__all__ = ["MAX_POINTS", "LiveModel"]

#: The most steps of a run the page gets (every stride-th one).
MAX_POINTS = 1000
_DROPS = len(wire.DROP_REASONS)
#: Optimality errors below this many ulps of the bound are round-off (agents.results.plots.ROUND_OFF_ULPS,
#: not imported: that would load matplotlib into the launcher while the agents start).
ROUND_OFF_ULPS = 4.0


class LiveModel:
    """The live view's record of one run.

    Parameters
    ----------
    scenario : scenarios.Scenario
        The run's scenario (as ``swarm monitor`` needs it).
    run : int
        The run's :func:`agents.transport.wire.run_hash`.
    max_points : int
    meta : bool
        Send the ``meta`` event (False: a reader that does not draw the baseline skips computing it).
    """

    def __init__(self, scenario, run, *, max_points=MAX_POINTS, meta=True):
        self.scenario, self.run, self.n, self.d = scenario, run, scenario.n, scenario.dim
        self.plan = plan_run(scenario)
        self.collector = Collector(scenario, self.plan)
        self.steps = self.collector.steps
        self.stride = max(1, math.ceil(self.steps / max_points))
        self.law = scenario.law()
        self.spec = tracking_spec(scenario)
        self.edges = [] if scenario.all_to_all else [[int(i), int(j)] for i, j in self.plan.edges()]
        #: A range run's links by step, ``{k: [[i, j], ...]}``, as they are reported (:meth:`set_links`).
        self.step_links = {}
        self.phase, self.reason = "waiting", ""
        self.alive, self.done, self.silent, self.departed = set(), set(), set(), set()
        self.token_gone = {}
        self.last_step = [-1] * self.n
        self.last_heard = [None] * self.n
        #: Messages on the run's keys that the view could not use, by reason.
        self.drops = dict.fromkeys(wire.DROP_REASONS, 0)
        self.estimates = {}
        self._emitted, self._estimates_emitted = -1, 0
        self._meta_sent = not meta
        self._bounds = {}
        self._status_key = None
        #: The view saw the monitor's START: every step's report comes (in any order), none is missed.
        self.saw_start = False

    # -- samples (the feed's thread) ------------------------------------------------
    def on_telemetry(self, key, buf, now):
        """Take one sample of ``agent/<i>/telemetry`` (READY, TELEMETRY, DONE, SILENT)."""
        msg = wire.decode_counted(buf, self.run, self.drops)
        if msg is None or msg.kind == wire.WAKE:
            return
        if not 0 <= msg.sender < self.n or not key.endswith(f"/{msg.sender}/telemetry"):
            self.drops["unknown_sender" if not 0 <= msg.sender < self.n else "foreign"] += 1
            return
        i = msg.sender
        self.last_heard[i] = now
        if msg.kind == wire.TELEMETRY:
            if self.last_step[i] < 0 and msg.step > 0 and not self.saw_start:
                self._joined_late(i, msg.step)
            dropped = self.collector.add(msg)
            if dropped is not None:
                self.drops[dropped] += 1
                return
            self.last_step[i] = max(self.last_step[i], msg.step + msg.round - 1)
            self.phase = "running" if self.phase == "waiting" else self.phase
            self.silent.discard(i)
        elif msg.kind == wire.DONE:
            self.done.add(i)
        elif msg.kind == wire.SILENT and len(msg.payload) == 1 and 0 <= msg.payload[0] < self.n:
            self.silent.add(int(msg.payload[0]))

    def _joined_late(self, i, first):
        """The view joined a run that was going: agent i's steps before ``first`` never come.

        They count as reported (with no numbers), so that later steps complete. A view that
        saw START was there before step 0: a later batch that arrives first is no late join,
        and the earlier ones still come.
        """
        c = self.collector
        first = min(first, c.steps + 1)
        missing = ~c.seen[:first, i]
        c.seen[:first, i] = True
        c.count[:first] += missing

    def on_done(self, key, buf):
        """Take one sample of ``agent/<i>/done`` (the end-of-run announcement)."""
        msg = wire.decode_counted(buf, self.run, self.drops)
        if msg is not None and msg.kind == wire.DONE and 0 <= msg.sender < self.n:
            self.done.add(msg.sender)

    def on_token(self, key, put, now):
        """Take one liveliness sample of ``alive/<i>`` (``put``: appeared, else withdrawn)."""
        who = key.rsplit("/", 1)[-1]
        if not who.isdigit() or int(who) >= self.n:
            return
        i = int(who)
        if put:
            self.alive.add(i)
            self.token_gone.pop(i, None)
        else:
            self.alive.discard(i)
            self.token_gone.setdefault(i, now)

    def on_control(self, buf):
        """Take one sample of ``control``: START, STOP, ABORT, END."""
        msg = wire.decode_counted(buf, self.run, self.drops)
        if msg is None or self.phase in ("completed", "failed", "interrupted"):
            return
        if msg.kind == wire.START and self.phase == "waiting":
            self.phase, self.saw_start = "running", True
        elif msg.kind == wire.STOP and self.phase == "running":
            self.phase = "stopping"
        elif msg.kind == wire.END:  # the monitor collected every step: the status it writes
            from agents.monitor.run import final_status

            self.collector.update()
            self.phase, self.reason = final_status(self.scenario, self.collector)[2:]
        elif msg.kind == wire.ABORT:
            self.phase = "interrupted" if msg.sender == wire.LAUNCHER else "failed"

    def on_estimate(self, buf):
        """Take one sample of ``estimate`` (the fusion's ESTIMATE of a time step)."""
        msg = wire.decode_counted(buf, self.run, self.drops)
        if msg is not None and msg.kind == wire.ESTIMATE and len(msg.payload) == self.d:
            self.estimates.setdefault(msg.step, np.array(msg.payload))

    def finish(self, status, reason=""):
        """Record how the run ended (from the engine's result)."""
        self.phase, self.reason = status, reason

    # -- ticks -----------------------------------------------------------------------
    def tick(self, now):
        """Return the list of new events ``(kind, data)`` for the page (possibly empty)."""
        events = []
        if not self._meta_sent:
            self._meta_sent = True
            events.append(("meta", self.meta()))
        self._settle_departures(now)
        self.collector.update()
        if self.phase in ("running", "stopping") and len(self.done | self.departed) == self.n:
            self.phase = "ended"
        points = self._new_points()
        if points:
            events.append(("points", points))
        status = self.status(now)
        key = repr(status)
        if key != self._status_key:
            self._status_key = key
            events.append(("status", status))
        return events

    def meta(self):
        """Return the scenario's part of the page: what does not change during the run."""
        sc, law = self.scenario, self.law
        net = None if sc.all_to_all else sc["network"]
        block = {"scenario": sc.name, "description": sc.resolved.get("description", ""),
                 "n": self.n, "dim": self.d, "steps": self.steps, "stride": self.stride,
                 "target": as_list(sc.target), "start": as_list(sc.positions), "edges": self.edges,
                 "graph": "all-to-all" if net is None else net["graph"],
                 "rounds_per_step": 1 if net is None else net["rounds_per_step"],
                 "estimator": None if net is None else net["estimator"],
                 "constraint": _constraint(sc), "reasons": list(wire.DROP_REASONS),
                 "floor": ROUND_OFF_ULPS * float(np.finfo(float).eps) * max(lower_bound(sc.c, sc.dim), 1.0),
                 "baseline": None, "truth": None}
        if self.spec is None:
            base = run_all_to_all(law, sc.positions, self.steps, tolerance=sc["control"]["tolerance"])
            ks = np.arange(0, len(base.optimality_error), self.stride)
            block["baseline"] = [[int(k), e] for k, e in zip(ks, as_list(base.optimality_error[ks]))]
        else:
            t = np.arange(self.spec.steps) * self.spec.dt
            block["truth"] = as_list([self.spec.motion.position(tk) for tk in t], 6)
            block["dt"], block["gradient_steps"] = self.spec.dt, self.spec.gradient_steps
        return block

    def _settle_departures(self, now):
        for i, since in self.token_gone.items():
            if i not in self.done and i not in self.departed and now - since >= GRACE_S:
                self.departed.add(i)
                self.collector.depart(i)

    def _new_points(self):
        c = self.collector
        last = c.complete if c.converged_at is None else min(c.complete, c.converged_at)
        points = []
        for k in range(self._emitted + 1, last + 1):
            if k % self.stride and k != self.steps:
                continue
            alive = c.alive_mask(k + 1)[k]
            s = np.where(alive[:, None], c.positions[k], np.nan)
            err, cons = self._measures(k, c.positions[k], alive)
            points.append([k, err, cons, as_list(s, 6)])
        self._emitted = max(self._emitted, last)
        est = []
        while self._estimates_emitted in self.estimates:
            j = self._estimates_emitted
            est.append([j, *as_list(self.estimates[j], 6)])
            self._estimates_emitted += 1
        return {"steps": points, "estimates": est} if points or est else None

    def _measures(self, k, s, alive):
        G_hat = None if self.scenario.all_to_all else self.collector.G_hat[k]
        if self.spec is None:
            return step_measures(self.law, s, G_hat, alive, bounds=self._bounds)
        j = min(k // self.spec.gradient_steps, self.spec.steps - 1)
        truth = self.scenario.law(p=self.spec.motion.position(j * self.spec.dt))
        used = self.estimates.get(j)
        return step_measures(truth, s, G_hat if used is not None else None, alive, bounds=self._bounds,
                             law_for_consensus=None if used is None else self.scenario.law(p=used))

    def agent_state(self, i, now):
        """Return agent ``i``'s state: waiting, running, done, departed or silent."""
        if i in self.departed:
            return "departed"
        if i in self.done:
            return "done"
        heard = self.last_heard[i]
        quiet = heard is not None and self.phase in ("running", "stopping") and now - heard > self.scenario.timeout_s
        if i in self.silent or quiet:
            return "silent"
        return "running" if i in self.alive or self.last_step[i] >= 0 else "waiting"

    def set_links(self, k, pairs):
        """Take the links ``(i, j)`` of step ``k`` of a range run (``network.links = "range"``)."""
        self.step_links[int(k)] = sorted([min(int(i), int(j)), max(int(i), int(j))] for i, j in pairs)

    def edges_at(self, k):
        """Return the links of step ``k`` among the sensors still in the run: a range run's latest
        reported links up to step ``k`` (its initial graph before any), else the fixed graph's."""
        known = [j for j in self.step_links if j <= k]
        edges = self.step_links[max(known)] if known else self.edges
        gone = self.departed
        return [e for e in edges if e[0] not in gone and e[1] not in gone]

    def status(self, now):
        """Return the latest state of the run and of every agent."""
        c, d = self.collector, self.d
        drops_at = d + d * d + self.plan.telemetry_extra  # after s_i, G_hat_i and any own estimate
        agents = []
        for i in range(self.n):
            k = self.last_step[i]
            row = c.rows[k, i] if k >= 0 else None
            agents.append({"id": i, "state": self.agent_state(i, now), "step": k,
                           "position": as_list(row[:d] if row is not None else self.scenario.positions[i], 6),
                           "drops": [] if row is None else [int(v) for v in row[drops_at:drops_at + _DROPS]]})
        totals = [sum(a["drops"][r] for a in agents if a["drops"]) for r in range(_DROPS)]
        return {"phase": self.phase, "reason": self.reason, "complete": int(c.complete),
                "stopped_at": c.converged_at, "agents": agents, "drops": totals,
                "view_drops": [self.drops[r] for r in wire.DROP_REASONS],
                "edges": self.edges_at(int(c.complete))}


def _constraint(scenario):
    con = scenario["constraint"]
    if con["kind"] == "ellipse":
        return {"kind": "ellipse", "center": list(con["center"]), "semi_axes": list(con["semi_axes"])}
    if con["kind"] == "altitude":
        return {"kind": "altitude", "altitudes": list(scenario["sensors"]["altitudes"])}
    return {"kind": con["kind"]}
