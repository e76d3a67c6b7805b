"""One sensor of a tracking run (Algorithm 1) on the processes engine.

A :class:`TrackingSensor` is a :class:`agents.agent.sensor.Sensor` whose law changes every
time step: at the first gradient step of time step ``k`` (``t_k = k dt``) it

1. computes the true target ``p_k = motion.position(k * dt)`` (the simulated world),
   draws ``z_ik``, the next standard normal of its own stream
   :func:`consensus.tracking.central.noise_stream` ``(seed, i)`` (one draw per time step, the
   stream used for nothing else), and measures
   ``m_i = consensus.tracking.central.measure_range(p_k, s_i, sigma_i, z_ik)``;
2. publishes RANGE (step ``k``, payload ``s_i`` then ``m_i``, float64) on
   ``agent/<i>/range``;
3. waits for the fusion's ESTIMATE of step ``k`` on ``estimate`` (payload ``p_hat_k``)
   with a blocking ``recv()`` bounded by the link's watchdog (``network.timeout_s``);
4. steps with ``dataclasses.replace(law, p=p_hat_k)`` for ``gradient_steps_per_update``
   gradient steps (the dac or the all-to-all step of :class:`~agents.agent.sensor.Sensor`).

Estimate messages that are malformed, of another run, not from the monitor, of the
wrong length or of an earlier step are dropped and counted by reason like round
messages; one of a later step is kept until its step comes.

Start-up (in :func:`agents.agent.process.run_agent`, for a scenario with ``[tracking]``): the
neighbour handshake of :class:`agents.transport.link.SensorLink`,
then the fusion's, then READY until START. Before READY the sensor proves both directions of the fusion's path
(:meth:`TrackingSensor.join_fusion`): it repeats a HELLO on its range key until a
HELLO from the fusion on ``estimate`` lists it. A message sent before the receiving
subscription has propagated is lost silently; this way neither the range of step 0
nor the estimate of step 0 can be.
"""

from dataclasses import replace

import numpy as np
import zenoh

from agents.transport import wire
from agents.agent.sensor import Sensor
from agents.transport.link import EARLY_LIMIT
from consensus.tracking.ranging import measure_range, noise_stream
from scenarios.tracking_schema import tracking_spec

__all__ = ["ESTIMATE_CHANNEL", "TrackingSensor"]

#: Capacity of an agent's estimate channel: a ring (it holds the fusion's hellos until step
#: 0, and a flood of messages on the key can never stall the session; it drops the oldest).
ESTIMATE_CHANNEL = 1 << 12
HELLO_PERIOD_S = 0.05


class TrackingSensor(Sensor):
    """A sensor that measures its range, publishes it and steers by the fusion's estimate.

    Parameters
    ----------
    scenario : scenarios.Scenario
        With a ``[tracking]`` table.
    plan : agents.plan.RunPlan
    i : int
    link : agents.transport.link.SensorLink
    heard_degrees : dict int -> int
    session : zenoh.Session
    keys : agents.transport.wire.Keys
    """

    def __init__(self, scenario, plan, i, link, heard_degrees, session, keys):
        super().__init__(scenario, plan, i, link, heard_degrees)
        spec = tracking_spec(scenario)
        self.law = scenario.law(p=spec.initial_estimate)
        self.per_update = spec.gradient_steps
        self.steps = spec.steps * spec.gradient_steps
        self.motion, self.dt = spec.motion, spec.dt
        self.sigma = float(scenario["sensors"]["sigmas"][i])
        self.noise = noise_stream(scenario.seed, i)
        self.d = scenario.dim
        self._steer = self.law
        self._early = {}
        self._estimate_key = keys.estimate
        self._estimates = session.declare_subscriber(keys.estimate,
                                                     zenoh.handlers.RingChannel(ESTIMATE_CHANNEL))
        self._range = session.declare_publisher(keys.range(i),
                                                congestion_control=zenoh.CongestionControl.BLOCK)

    def wait_for_law(self, step, s_i=None):
        """Return the law of gradient step ``step`` taken from ``s_i``.

        At the first gradient step of a time step: measure, publish and wait for the
        estimate (see the module). ``s_i = None`` asks for the law of the initial local
        terms: about ``tracking.initial_estimate``.
        """
        if s_i is None:
            return self.law
        if step % self.per_update == 0:
            k = step // self.per_update
            self.measure(k, s_i)
            self._steer = replace(self.law, p=self.estimate(k))
        return self._steer

    def measure(self, k, s_i):
        """Measure the range to the true target of time step ``k`` from ``s_i``; publish it."""
        p = self.motion.position(k * self.dt)
        m = measure_range(p, s_i, self.sigma, self.noise.standard_normal())
        link = self.link
        self._range.put(wire.encode(wire.RANGE, link.run, self.i, k, -1, link.degree, np.append(s_i, m)))

    def estimate(self, k):
        """Return the fusion's estimate of time step ``k``, shape (d,), waiting for it.

        Raises
        ------
        WaitTimeout
            No usable estimate for ``network.timeout_s``.
        Aborted
            The run was aborted while waiting.
        """
        hit = self._early.pop(k, None)
        if hit is not None:
            return hit
        link, watchdog = self.link, self.link.watchdog
        watchdog.waiting_key = self._estimate_key
        while True:
            msg = wire.decode_counted(self._estimates.recv().payload.to_bytes(), link.run, link.drops)
            if msg is None:
                continue
            if msg.kind == wire.WAKE:
                self._on_wake(msg, k)
                continue
            reason = self._sort(msg, k)
            if reason is None:
                watchdog.progress += 1
                return msg.payload
            if reason:
                link.drops[reason] += 1

    def _sort(self, msg, k):
        """Return None to use ``msg``, "" to pass over it, else the reason it is dropped."""
        if msg.sender != wire.MONITOR:
            return "unknown_sender"
        if msg.kind == wire.HELLO:
            return ""  # the fusion's last handshake messages
        if msg.kind != wire.ESTIMATE:
            return "foreign"
        if len(msg.payload) != self.d:
            return "wrong_shape"
        if msg.step < k:
            return "stale"
        if msg.step == k:
            return None
        if len(self._early) >= EARLY_LIMIT:
            return "overflow"
        self._early.setdefault(msg.step, msg.payload)
        return ""

    def _on_wake(self, msg, k):
        self.link.check_wake(msg, f"no estimate of time step {k} from the fusion")

    def join_fusion(self, deadline):
        """Repeat a HELLO on the range key until the fusion's HELLO on ``estimate`` lists us.

        Raises
        ------
        WaitTimeout
            No answer before ``deadline``.
        Aborted
            The run was aborted meanwhile.
        """
        hello = wire.encode(wire.HELLO, self.link.run, self.i, -1, -1, self.link.degree)
        self.link.repeat_until(self._acknowledged, lambda: self._range.put(hello), HELLO_PERIOD_S, deadline,
                               "no answer from the fusion (monitor)")

    def _acknowledged(self):
        while (sample := self._estimates.try_recv()) is not None:
            msg = wire.decode_counted(sample.payload.to_bytes(), self.link.run, self.link.drops)
            if msg is None:
                continue
            if msg.kind == wire.HELLO and msg.sender == wire.MONITOR and self.i in msg.payload:
                return True
        return False
