"""One sensor as an OS process: its own G_hat_i by consensus with its neighbours over Zenoh.

Protocol of a run (keys under ``swarm/<run_id>``, messages in :mod:`agents.wire`):

1. The agent opens a client session to the router and declares, in this order, one
   FIFO subscriber per neighbour on ``agent/<j>/state``, its publishers and a callback
   subscriber on ``control``.
2. Handshake: it publishes HELLO (round -1, its degree, the ids it has heard) on
   ``agent/<i>/state`` every 20 ms until it has heard every neighbour and every
   neighbour has listed it, then one last HELLO. A message published before the
   receiving subscription has propagated is lost silently; the two-way proof
   guarantees that round 0 is not. Metropolis-Hastings weights come from the
   degrees in the hellos (checked against the scenario's graph).
3. It declares its liveliness token ``alive/<i>`` and publishes READY on
   ``agent/<i>/telemetry`` every 50 ms until START arrives on ``control``. The monitor
   publishes START (repeatedly, until every agent's step-0 telemetry arrived) once it
   has all n tokens and all n READYs (which prove the telemetry path).
4. Steps: the exact per-sensor arithmetic of :func:`consensus.dac.run_distributed`
   (``move``, ``local_term``, ``first_round``, ``mix``; neighbours summed in increasing
   id order), on plain floats (:mod:`consensus.local`), one STATE message per round; TELEMETRY (position, G_hat_i, drop counts)
   of every step, in batches of consecutive steps; DONE after the last one.
5. Without ``[network]`` every agent sends its phi_i to all others and moves with the
   exact G = sum_j phi_j (increasing j): the all-to-all law, Euler only.
6. Early stop (``control.tolerance``): the monitor publishes STOP; the sensors agree on
   a common last step through the ``stop`` header field
   (:meth:`agents.transport.SensorLink.agree_stop`).
7. After DONE the agent waits (at most ``network.timeout_s``) for the monitor's END,
   sent once every DONE has arrived: its teardown then takes no CPU from the sensors
   still running.

With ``[tracking]`` the sensor is :class:`agents.tracking_agent.TrackingSensor`: every
time step it measures its range, publishes it and steers by the estimate of the fusion
(:mod:`agents.fusion`, in the monitor), through :meth:`Sensor.law_at`.

Every wait is bounded (``network.timeout_s``, and a start-up allowance); ABORT on
``control`` ends the agent at once.

8. With estimator ``"flow"`` or a ``[faults]`` table the loop is
   :class:`agents.robust_sensor.RobustSensor`: it survives neighbours that leave and
   applies the scenario's fault injections (:mod:`agents.faults`).

Usage (normally started by the launcher)::

    python -m agents.agent SCENARIO --id I --run-id R --connect ENDPOINT
"""

import sys
import time

from agents import wire
from agents.transport import Aborted, WaitTimeout
from consensus.graphs import graph_edges, local_weights, neighbour_lists
from consensus.local import PlacementError, first_round, mix
from scenarios.fields import ScenarioError

__all__ = ["ENGINE_ESTIMATORS", "Sensor", "check_supported", "main", "plan_for", "run_agent",
           "startup_timeout"]

#: Estimators the processes engine runs.
ENGINE_ESTIMATORS = ("dac", "flow")
_GRAPH_PARAMS = ("edges", "radius", "p", "k", "rows", "cols")


def check_supported(scenario):
    """Raise :class:`ScenarioError` for what the processes engine does not run."""
    ctl = scenario["control"]
    if ctl["integrator"] != "euler":
        raise ScenarioError(f"control.integrator: {ctl['integrator']!r} is not available on the "
                            "processes engine (euler only); use --engine reference")
    if not scenario.all_to_all and scenario["network"]["estimator"] not in ENGINE_ESTIMATORS:
        raise ScenarioError(f"network.estimator: {scenario['network']['estimator']!r} is not available "
                            f"on the processes engine (expected one of: {', '.join(ENGINE_ESTIMATORS)})")


def startup_timeout(scenario):
    """Return the longest the start-up (imports, connections, handshake) may take, in s."""
    return scenario.timeout_s + 30.0 + 0.6 * scenario.n


def plan_for(scenario, i):
    """Return ``(neighbours, degrees, max_degree)`` of sensor ``i`` (all others without [network])."""
    n = scenario.n
    if scenario.all_to_all:
        return [j for j in range(n) if j != i], {j: n - 1 for j in range(n)}, n - 1
    net = scenario["network"]
    params = {k: net[k] for k in _GRAPH_PARAMS if k in net}
    lists = neighbour_lists(graph_edges(net["graph"], n, seed=scenario.seed, **params), n)
    degrees = {j: len(lists[j]) for j in range(n)}
    return list(lists[i]), degrees, max(degrees.values())


class Sensor:
    """The loop of one sensor: a thin shell over :mod:`consensus.dac`.

    Parameters
    ----------
    scenario : scenarios.Scenario
    i : int
    link : agents.transport.SensorLink
    heard_degrees : dict int -> int
        The neighbours' degrees from their hellos.
    """

    def __init__(self, scenario, i, link, heard_degrees):
        self.i, self.n, self.link = i, scenario.n, link
        self.law = scenario.law()
        self.s0 = scenario.positions[i]
        self.steps = scenario["control"]["steps"]
        self.all_to_all = scenario.all_to_all
        neighbours, degrees, max_degree = plan_for(scenario, i)
        for j in neighbours:
            if heard_degrees.get(j) != degrees[j]:
                raise ScenarioError(f"sensor {i}: neighbour {j} reports degree {heard_degrees.get(j)} but "
                                    f"the scenario's graph gives {degrees[j]}: the agents run different scenarios")
        if not self.all_to_all:
            net = scenario["network"]
            self.rounds = net["rounds_per_step"]
            self.w_ii, self.w = local_weights(i, {i: degrees[i], **heard_degrees}, neighbours,
                                              kind=net["weights"], max_degree=max_degree)

    def law_at(self, step, s_i=None):
        """Return the law of gradient step ``step``, taken from position ``s_i``.

        The hook a moving-target estimate replaces (:mod:`agents.tracking_agent`);
        ``s_i = None`` asks for the law of the initial local terms.
        """
        return self.law

    def run(self):
        """Run every step; return the last step reported."""
        return self._run_all_to_all() if self.all_to_all else self._run_dac()

    def _run_dac(self):
        # consensus.dac.run_distributed for one sensor, on plain floats (consensus.local):
        # positions are d-tuples, x and G_hat flat row-major d * d sequences.
        link, i, n, w_ii = self.link, self.i, self.n, self.w_ii
        weights = [self.w[j] for j in link.neighbours]
        law = self.law_at(0)
        s = tuple(float(v) for v in self.s0)
        phi = law.local(i).phi(s)
        x = phi
        G_hat = [n * v for v in x]
        link.report(0, s, G_hat)
        k = 0
        while k < self.steps and not link.agree_stop(k):
            local = self.law_at(k, s).local(i)
            link.send(k, 0, x)
            s = local.move(s, G_hat)
            phi_new = local.phi(s)
            x = first_round(x, w_ii, zip(weights, link.gather(k, 0)), phi_new, phi)
            phi = phi_new
            for r in range(1, self.rounds):
                link.send(k, r, x)
                x = mix(x, w_ii, zip(weights, link.gather(k, r)))
            k += 1
            G_hat = [n * v for v in x]
            link.report(k, s, G_hat)
        return k

    def _run_all_to_all(self):
        link, i = self.link, self.i
        law = self.law_at(0)
        s = tuple(float(v) for v in self.s0)
        phi = law.local(i).phi(s)
        link.report(0, s, [self.n * v for v in phi])
        k = 0
        while k < self.steps and not link.agree_stop(k):
            local = self.law_at(k, s).local(i)
            phi = local.phi(s)  # about this step's target
            link.send(k, 0, phi)
            terms = link.gather(k, 0)  # every other sensor, in increasing id order
            terms.insert(i, phi)
            G = terms[0]
            for term in terms[1:]:
                G = [a + b for a, b in zip(G, term)]
            s = local.move(s, G)
            k += 1
            link.report(k, s, G)
        return k


def run_agent(scenario, i, run_id, connect, *, zenoh_config=None):
    """Run sensor ``i`` of a run until it ends; return the exit code (0, 1 or 130).

    Raises
    ------
    ValueError
        For a bad id, run id or endpoint (the command line turns it into exit 2).
    """
    import zenoh

    from agents import faults
    from agents.zconfig import client_config

    if not 0 <= i < scenario.n:
        raise ValueError(f"--id: {i} is not a sensor of this scenario (0..{scenario.n - 1})")
    check_supported(scenario)
    keys = wire.Keys(run_id)
    neighbours, degrees, _ = plan_for(scenario, i)
    shape = (scenario.dim, scenario.dim)
    deadline = time.monotonic() + startup_timeout(scenario)
    try:
        session = zenoh.open(client_config(connect, timeout_s=startup_timeout(scenario),
                                           zenoh_config=zenoh_config, lease_ms=faults.lease_ms(scenario)))
    except zenoh.ZError as exc:
        print(f"swarm agent {i}: cannot connect to {connect}: {exc}", file=sys.stderr)
        return 1
    link = None
    try:
        link = faults.open_link(session, keys, scenario, i, neighbours, degrees[i], shape)
        sensor = _make_sensor(scenario, i, link, link.handshake(deadline), session, keys, deadline)
        link.announce(deadline)
        last = sensor.run()
        link.done(last)
        link.linger(scenario.timeout_s)
        return 0
    except faults.ScheduledExit as exc:
        print(f"swarm agent {i}: {exc}", file=sys.stderr)
        return faults.EXIT_LEFT
    except (WaitTimeout, PlacementError, ScenarioError, faults.Isolated) as exc:
        if link is not None:
            faults.report_failure(link, exc)
        print(f"swarm agent {i}: {exc}", file=sys.stderr)
        return 1
    except Aborted as exc:
        print(f"swarm agent {i}: {exc}", file=sys.stderr)
        return 130
    finally:
        if link is not None:
            link.close()
        session.close()


def _make_sensor(scenario, i, link, heard_degrees, session, keys, deadline):
    """Return the sensor of a run; a tracking sensor has joined the fusion before READY."""
    if "tracking" in scenario.resolved:
        from agents.tracking_agent import TrackingSensor

        sensor = TrackingSensor(scenario, i, link, heard_degrees, session, keys)
        sensor.join_fusion(deadline)
        return sensor
    from agents import faults

    return faults.make_sensor(scenario, i, link, heard_degrees)


def main(argv=None):
    """Entry point of ``python -m agents.agent`` (the flags of ``swarm agent``)."""
    from agents.cli import main as cli_main

    return cli_main(["agent", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
