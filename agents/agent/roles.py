"""Which link and which sensor loop a run plan asks for: the one place that knows every role.

- a run whose links follow the positions (``network.links = "range"``): a
  :class:`~agents.transport.range_link.RangeLink` and the
  :class:`~agents.agent.range_sensor.RangeSensor` loop;
- a run that survives departures (estimator ``"flow"`` or a ``[faults]`` table): a
  :class:`~agents.transport.robust_link.RobustLink` and the
  :class:`~agents.agent.robust.RobustSensor` loop;
- a ``[tracking]`` run with the central fusion: the
  :class:`~agents.agent.tracking.TrackingSensor` (it joins the fusion before READY);
- a ``[tracking]`` run with ``fusion = "consensus"``: the
  :class:`~agents.agent.consensus_tracking.ConsensusTrackingSensor` (its own filter; round
  messages of ``plan.round_size`` numbers, telemetry rows with its estimate);
- otherwise the plain :class:`~agents.agent.sensor.Sensor` over a
  :class:`~agents.transport.link.SensorLink` (a fixed graph), whatever the estimator: the
  loop runs its per-sensor definition (:mod:`consensus.estimators.base`).

On a fixed graph the hellos carry the fingerprint of the agent's optimal weights or
finite-time plan (:mod:`agents.agent.fingerprint`).
"""

from agents.agent.consensus_tracking import ConsensusTrackingSensor
from agents.agent.fingerprint import consensus_fingerprint, tag_floats
from agents.agent.range_sensor import RangeSensor
from agents.agent.robust import RobustSensor
from agents.agent.sensor import Sensor
from agents.agent.tracking import TrackingSensor
from agents.plan import estimator_of, faults_of
from agents.transport.link import SensorLink
from agents.transport.range_link import RangeLink
from agents.transport.robust_link import RobustLink

__all__ = ["make_sensor", "open_link"]


def open_link(session, keys, scenario, plan, i, *, fresh=False):
    """Return the link of sensor ``i``: a RobustLink when the run survives departures.

    ``fresh``: this is the first process of sensor ``i`` in the run (see RobustLink).
    """
    shape = (plan.dim, plan.dim)
    args = (session, keys, i, plan.n, plan.neighbours[i], plan.degrees[i], shape, plan.timeout_s)
    widths = {"size": plan.round_size, "row_extra": plan.telemetry_extra} if plan.consensus_fusion else {}
    if not plan.survives_departures:
        link = SensorLink(*args, **widths)
        link.hello_tag = tag_floats(consensus_fingerprint(scenario, plan))
        return link
    faults = faults_of(scenario)
    estimator = estimator_of(scenario)
    if plan.moving_links:
        return RangeLink(*args, side=sum(plan.range_links), s0=scenario.positions[i], flow=estimator.per_neighbour,
                         loss=faults["loss"], delay_s=faults["delay_s"], seed=scenario.seed, fresh=fresh)
    if hasattr(estimator, "round_size") and not widths:  # the running sums of rounds that survive loss
        widths = {"size": estimator.round_size(plan.dim)}
    return RobustLink(*args, flow=estimator.per_neighbour, loss=faults["loss"],
                      delay_s=faults["delay_s"], seed=scenario.seed, rejoins=plan.rejoins, fresh=fresh, **widths)


def make_sensor(scenario, plan, i, link, heard_degrees, session, keys, deadline):
    """Return the sensor loop of sensor ``i``; a tracking sensor has joined the fusion."""
    if plan.consensus_fusion:
        return ConsensusTrackingSensor(scenario, plan, i, link, heard_degrees)
    if plan.tracking:
        sensor = TrackingSensor(scenario, plan, i, link, heard_degrees, session, keys)
        sensor.join_fusion(deadline)
        return sensor
    if plan.moving_links:
        return RangeSensor(scenario, plan, i, link, heard_degrees)
    if plan.survives_departures:
        return RobustSensor(scenario, plan, i, link, heard_degrees)
    return Sensor(scenario, plan, i, link, heard_degrees)
