"""The launcher's watch over its children while a run goes.

- An agent that dies before the run has started may not have declared its liveliness
  token yet (it died while importing): nobody else can see it go. The launcher, which
  sees its child end, publishes GONE on ``control`` naming it, repeated every
  :data:`NOTICE_PERIOD_S` until the first step is complete, so that the neighbours'
  handshakes and the monitor's choice of starters do not wait for it.
- A monitor that dies (killed, crashed) is started again, at most
  :data:`MONITOR_RESTARTS` times; the new one recovers the steps it missed from the
  agents' telemetry caches (:mod:`agents.monitor.recovery`).
- An agent with ``faults.crashes[k].restart_after_s = T`` is started again (a fresh
  process, child ``agent <i> restarted``) T s after the launcher saw it end; it rejoins the
  running swarm by itself (:mod:`agents.transport.rejoin`).
"""

import time

from agents import timeline
from agents.transport import wire

__all__ = ["MONITOR_RESTARTS", "NOTICE_PERIOD_S", "Supervisor"]

NOTICE_PERIOD_S = 0.25
#: How many times a dead monitor is replaced before the run is given up.
MONITOR_RESTARTS = 3
#: Exit codes of a monitor that ended the run itself (done, failed, interrupted).
MONITOR_VERDICTS = (0, 1, 130)


class Supervisor:
    """Watch the children of a run: GONE notices, monitor restarts.

    Parameters
    ----------
    session : zenoh.Session
        The launcher's session.
    keys : agents.transport.wire.Keys
    plan : agents.plan.RunPlan
    children : agents.engines.children.Children
    start_monitor : callable bool -> Popen
        Starts the monitor (``True``: a replacement that recovers a running run).
    restarts : dict int -> float, optional
        ``restart_after_s`` by agent.
    start_agent : callable (int, str) -> Popen, optional
        Starts agent ``i`` as the child of that name.
    """

    def __init__(self, session, keys, plan, children, start_monitor, restarts=None, start_agent=None):
        self._session, self._keys, self._plan = session, keys, plan
        self._children, self._start_monitor = children, start_monitor
        self._restarts, self._start_agent = dict(restarts or {}), start_agent
        #: Agent -> Unix time its new process was started; when each was seen ended.
        self.restarted, self._ended = {}, {}
        #: Set once the monitor reported a complete step (the run has started).
        self.started = False
        #: Agents seen dead before the start; how often the monitor was replaced.
        self.gone, self.monitor_restarts = set(), 0
        self._last_notice = 0.0

    def on_progress(self, step):
        """Note the monitor's count of complete steps (a zenoh callback)."""
        if step >= 0 and not self.started:
            self.started = True
            timeline.mark("start")

    def wait(self, monitor):
        """Wait for the monitor's verdict; return None, or what went wrong with the children."""
        plan = self._plan
        limit = plan.startup_s + 60.0 + plan.steps * plan.timeout_s
        deadline = time.monotonic() + limit
        while True:
            self._children.note_exits()
            code = monitor.poll()
            if code in MONITOR_VERDICTS:
                return None
            if code is not None:
                if self.monitor_restarts >= MONITOR_RESTARTS or plan.tracking:  # the fusion died with it
                    return (f"the monitor exited with code {code}: {self._children.last_error('monitor')} "
                            f"(replaced {self.monitor_restarts} times)")
                self.monitor_restarts += 1
                monitor = self._start_monitor(True)
            if time.monotonic() > deadline:
                return f"the monitor did not finish within {limit:.0f} s"
            self._notice_deaths()
            self._restart_agents()
            time.sleep(0.05)

    def _restart_agents(self):
        """Start a fresh process for each agent ``restart_after_s`` after it died (once; not after a normal end)."""
        now = time.monotonic()
        for i, after in self._restarts.items():
            proc = self._children.procs.get(f"agent {i}")
            if i in self.restarted or proc is None or proc.poll() in (None, 0):
                continue  # running, or it finished the run: nothing to restart
            ended = self._ended.setdefault(i, now)
            if now >= ended + after:
                self.restarted[i] = time.time()
                self._start_agent(i, f"agent {i} restarted")

    def _notice_deaths(self):
        if self.started or not self._plan.survives_departures:
            return
        for name, proc in self._children.procs.items():
            if name.startswith("agent ") and proc.poll() is not None and proc.returncode != 0:
                self.gone.add(int(name.split()[1]))
        now = time.monotonic()
        if self.gone and now - self._last_notice >= NOTICE_PERIOD_S:
            self._last_notice = now
            payload = [float(j) for j in sorted(self.gone)]
            try:
                self._session.put(self._keys.control,
                                  wire.encode(wire.GONE, self._keys.run, wire.LAUNCHER, -1, -1, 0, payload))
            except Exception:  # noqa: BLE001 - the session may be closing
                pass
