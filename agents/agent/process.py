"""The life of one sensor process: session, handshake, READY until START, the loop, DONE, END.

Protocol of a run (keys under ``swarm/<run_id>``, messages in :mod:`agents.transport.wire`):

1. The agent opens a client session to the router and declares, in this order, one
   FIFO subscriber per neighbour on ``agent/<j>/state``, its publishers and a callback
   subscriber on ``control`` (:class:`agents.transport.link.SensorLink`).
2. Handshake: it publishes HELLO (round -1, its degree, the ids it has heard) on
   ``agent/<i>/state`` until it has heard every neighbour and every neighbour has listed
   it, then one last HELLO. A message published before the receiving subscription has
   propagated is lost silently; the two-way proof guarantees that round 0 is not.
   Weights come from the scenario's graph, checked against the degrees in the hellos
   and, for optimal weights or finite-time rounds, their fingerprint in the hellos.
3. It declares its liveliness token ``alive/<i>`` and publishes READY on
   ``agent/<i>/telemetry`` until START arrives on ``control``. The monitor publishes
   START once it has all n tokens and all n READYs (which prove the telemetry path).
4. The sensor loop of :mod:`agents.agent.roles` runs every step (one STATE message per
   round, TELEMETRY in batches); DONE after the last one.
5. Early stop (``control.tolerance``): the monitor publishes STOP; the sensors agree on
   a common last step through the ``stop`` header field
   (:meth:`agents.transport.link.SensorLink.agree_stop`).
6. After DONE the agent waits for the monitor's END, sent once every DONE has arrived:
   its teardown then takes no CPU from the sensors still running. The wait is bounded
   by ``network.timeout_s`` plus the start-up allowance, time for a monitor that died to
   be replaced: a new monitor publishes REPLAY and every agent publishes again all the
   telemetry it has sent (:meth:`agents.transport.telemetry.TelemetryMixin.replay`).

7. A new process for a departed id (restarted by the launcher, or by hand) finds the
   swarm running during its handshake and rejoins it instead
   (:mod:`agents.transport.rejoin`): it runs from the agreed step K, skipping READY/START.

Every wait is bounded (``network.timeout_s``, and the plan's start-up allowance);
ABORT on ``control`` ends the agent at once.

Usage (normally started by the launcher)::

    python -m agents.agent SCENARIO --id I --run-id R --connect ENDPOINT
"""

import sys
import time

import zenoh

from agents import timeline
from agents.agent import exits
from agents.agent.robust import RobustSensor
from agents.agent.roles import make_sensor, open_link
from agents.fingerprint import fingerprint
from agents.plan import check_supported, plan_run
from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout, zenoh_message
from agents.transport.rejoin import Rejoin
from agents.transport.zconfig import check_endpoint, client_config
from consensus.problem.local import PlacementError
from scenarios.fields import ScenarioError

__all__ = ["check_agent_flags", "run_agent"]


def check_agent_flags(scenario, i, run_id, connect):
    """Raise ValueError naming the flag for a bad ``--id``, ``--run-id`` or ``--connect``."""
    if not 0 <= i < scenario.n:
        raise ValueError(f"--id: {i} is not a sensor of this scenario (0..{scenario.n - 1})")
    wire.check_run_id(run_id)
    check_endpoint(connect)


def _rejoin(scenario, plan, i, link, deadline, news):
    """Re-enter the running swarm (:mod:`agents.transport.rejoin`) and run to the end; return the last step."""
    if not plan.rejoins:
        raise WaitTimeout(f"{news}: impossible, a sensor rejoins only a run with network.estimator = 'flow' "
                          "and no [tracking] or range links")
    print(f"swarm agent {i}: {news}", file=sys.stderr, flush=True)
    start, degrees = link.rejoin(deadline, plan.steps)
    print(f"swarm agent {i}: back in the run from step {start} with neighbours {sorted(degrees)}",
          file=sys.stderr, flush=True)
    link.started = True
    return RobustSensor(scenario, plan, i, link, plan.degree_map()).run(start, degrees)


def run_agent(scenario, i, run_id, connect, *, zenoh_config=None, plan=None, scenario_fingerprint=None,
              fresh=False):
    """Run sensor ``i`` of a run until it ends; return the exit code (0, 1, 3, 4 or 130).

    4: its position or estimate stopped being finite (it sent DIVERGED to the monitor).
    ``plan`` and ``scenario_fingerprint``: the scenario's :func:`agents.plan.plan_run` and
    :func:`agents.fingerprint.fingerprint` of its resolved form, when already computed (the
    fork server computes them once for all its agents); default: computed here. ``fresh``:
    this is the first process of sensor ``i`` in the run, started with it (by the fork
    server): no earlier process of ``i`` can hold its liveliness token, so it does not ask.

    Raises
    ------
    ValueError
        For a bad id, run id or endpoint (the command line turns it into exit 2).
    """
    check_agent_flags(scenario, i, run_id, connect)
    check_supported(scenario)
    plan = plan_run(scenario) if plan is None else plan
    keys = wire.Keys(run_id)
    deadline = time.monotonic() + plan.startup_s
    try:
        session = zenoh.open(client_config(connect, timeout_s=plan.startup_s, zenoh_config=zenoh_config,
                                           lease_ms=plan.lease_ms))
    except zenoh.ZError as exc:
        print(f"swarm agent {i}: cannot connect to {connect}: {zenoh_message(exc)}", file=sys.stderr)
        return 1
    timeline.mark("session")
    link = None
    try:
        link = open_link(session, keys, scenario, plan, i, fresh=fresh)
        timeline.mark("subscribed")
        try:
            heard = link.handshake(deadline)
        except Rejoin as news:  # a departed sensor's new process: the swarm already runs
            last = _rejoin(scenario, plan, i, link, deadline, news)
        else:
            sensor = make_sensor(scenario, plan, i, link, heard, session, keys, deadline)
            # READY carries it: one scenario per run.
            link.fingerprint = fingerprint(scenario.resolved) if scenario_fingerprint is None else scenario_fingerprint
            link.announce(deadline)
            timeline.mark("start")
            timeline.write(f"agent {i}")
            last = sensor.run()
        link.done(last)
        # Long enough for a monitor that died to be replaced and to ask for a replay.
        link.linger(plan.timeout_s + plan.startup_s)
        return 0
    except exits.ScheduledExit as exc:
        print(f"swarm agent {i}: {exc}", file=sys.stderr)
        return exits.EXIT_LEFT
    except (WaitTimeout, PlacementError, ScenarioError, exits.Isolated, exits.Diverged) as exc:
        if link is not None:
            exits.report_failure(link, exc)
        print(f"swarm agent {i}: {exc}", file=sys.stderr)
        return exits.EXIT_DIVERGED if isinstance(exc, exits.Diverged) else 1
    except Aborted as exc:
        if link is not None:
            exits.report_failure(link, exc)  # the steps it made count (a diverged run keeps them)
        print(f"swarm agent {i}: {exc}", file=sys.stderr)
        return 130
    finally:
        if link is not None:
            link.close()
        session.close()
