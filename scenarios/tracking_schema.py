"""The ``[tracking]`` table: a moving target tracked by an EKF on the swarm's ranges.

``target.position`` is the target's TRUE initial position ``p(0)``; the EKF starts from
``tracking.initial_estimate``. Registered in :data:`scenarios.schema.SECTIONS` (read
before ``[faults]``, which :func:`check_faults` then checks against it); an absent
table means a static, known target (the placement problem alone).

``fusion``: ``"central"`` (Algorithm 1: one EKF fed by every range) or ``"consensus"``
(every sensor its own information filter, fused by consensus over ``[network]``:
:mod:`consensus.tracking.fusion`). Only the consensus fusion with estimator
``"flow"`` runs with ``[faults]``: the central filter is a single point of failure, and
the ``"dac"`` estimator keeps the mass of a sensor that left.
"""

from dataclasses import dataclass

import numpy as np

from consensus.estimators.registry import get
from consensus.tracking.cubature import UPDATES
from consensus.tracking.motion import MOTIONS, make_motion
from consensus.tracking.process import PROCESS_MODELS, start_state
from consensus.tracking.weighted import CONSENSUS_KINDS
from scenarios.process_schema import lag_matched_noise, read_covariance, velocity_model
from consensus.problem.placement import MIN_RANGE
from scenarios.estimator_schema import estimator_names
from scenarios.fields import (
    Errors,
    ScenarioError,
    check_keys,
    read_bool,
    read_choice,
    read_float,
    read_int,
    read_vector,
)

__all__ = ["COMMON_KEYS", "FUSIONS", "TrackingSpec", "check_faults", "gradient_step_count", "lag_matched_noise",
           "tracking_section", "tracking_spec"]

P = "tracking"
COMMON_KEYS = ("motion", "dt", "duration", "steps", "initial_estimate", "initial_covariance",
               "process_noise", "gradient_steps_per_update", "compare_stationary", "fusion", "consensus",
               "process_model", "initial_velocity_covariance", "update")
#: Values of ``tracking.fusion``; the first is the default.
FUSIONS = ("central", "consensus")
#: The default of ``tracking.consensus`` (its values: consensus.tracking.weighted.CONSENSUS_KINDS).
CONSENSUS_DEFAULT = "common_point"
MAX_STEPS = 10_000_000


def tracking_section(t, sc):
    """Return the resolved ``[tracking]`` table, or raise :class:`ScenarioError` naming the key."""
    errors, dim = Errors(), sc["dim"]
    motion = errors.read(read_choice, t, P, "motion", tuple(MOTIONS), required=True)
    out = {"motion": motion}
    if motion is not None:
        errors.read(_check_motion_keys, t, motion)
        if motion == "paper" and dim != 3:
            errors.add(ScenarioError(f"{P}.motion: 'paper' is the paper's 3D path and needs dim = 3, "
                                     f"got dim = {dim}"))
        out.update(errors.read(_motion_params, t, motion, sc) or {})
    out["dt"] = errors.read(read_float, t, P, "dt", required=True, low=0.0, low_open=True)
    if out["dt"] is not None:
        out.update(errors.read(_horizon, t, out["dt"]) or {})
    out["initial_estimate"] = errors.read(_initial_estimate, t, sc)
    out["initial_covariance"] = errors.read(read_covariance, t, dim)
    out["process_model"] = errors.read(read_choice, t, P, "process_model", PROCESS_MODELS, default=PROCESS_MODELS[0])
    if out["process_model"] == "constant_velocity":
        errors.check()
        out.update(errors.read(velocity_model, t, sc, out) or {})
    else:
        out["process_noise"] = errors.read(read_float, t, P, "process_noise", default=1.0, low=0.0)
        if "initial_velocity_covariance" in t:
            errors.add(ScenarioError(f"{P}.initial_velocity_covariance: only with "
                                     "tracking.process_model = 'constant_velocity'"))
    out["gradient_steps_per_update"] = errors.read(read_int, t, P, "gradient_steps_per_update", default=1,
                                                   low=1, high=100_000)
    out["compare_stationary"] = errors.read(read_bool, t, P, "compare_stationary", default=False)
    out["fusion"] = errors.read(read_choice, t, P, "fusion", FUSIONS, default=FUSIONS[0])
    if out["fusion"] is not None:
        errors.read(_check_network, sc, out["fusion"])
    if out["fusion"] == "consensus":
        out["consensus"] = errors.read(read_choice, t, P, "consensus", CONSENSUS_KINDS, default=CONSENSUS_DEFAULT)
    elif "consensus" in t:
        errors.add(ScenarioError(f"{P}.consensus: only with tracking.fusion = 'consensus'"))
    if "update" in t:  # the resolved table holds it when given (the default "ekf" otherwise)
        out["update"] = errors.read(read_choice, t, P, "update", UPDATES)
    errors.check()
    if out["steps"] * out["gradient_steps_per_update"] > MAX_STEPS:
        raise ScenarioError(f"{P}.steps: steps x gradient_steps_per_update exceeds {MAX_STEPS}")
    return out


def _check_network(sc, fusion):
    net = sc.get("network")
    estimator = get(net["estimator"]) if net else get("dac")
    if fusion == "consensus":
        if net is None:
            raise ScenarioError(f"{P}.fusion: 'consensus' needs a [network] (the graph of its consensus "
                                "rounds), e.g. --set network.graph=cycle")
        if not estimator.tracking_fusion:
            raise ScenarioError(f"network.estimator: a consensus-tracking run supports "
                                f"{estimator_names('tracking_fusion')} (its rounds fuse information, not G_hat), "
                                f"got {estimator.name!r}")
    elif not estimator.central_tracking:
        raise ScenarioError(f"network.estimator: a tracking run supports {estimator_names('central_tracking')} "
                            f"only with tracking.fusion = 'central', got {estimator.name!r}")


def check_faults(sc):
    """Refuse ``[faults]`` that a tracking run cannot survive (called by ``read_faults``).

    Parameters
    ----------
    sc : dict
        The scenario resolved so far, ``[tracking]`` included when present.
    """
    t = sc.get(P)
    if t is None:
        return
    if t["fusion"] != "consensus":
        raise ScenarioError(f"{P}: a tracking run with [faults] needs tracking.fusion = 'consensus' "
                            "(the central filter is a single point of failure); set it or remove [faults]")
    if not get(sc["network"]["estimator"]).survives_departures:
        raise ScenarioError(f"network.estimator: a consensus-tracking run with [faults] needs "
                            f"{estimator_names('survives_departures')} (it survives departures), "
                            f"got {sc['network']['estimator']!r}")


def _check_motion_keys(t, motion):
    own, errors = MOTIONS[motion][1], Errors()
    for key in t:
        if key in COMMON_KEYS or key in own:
            continue
        owners = [m for m, (_, names) in MOTIONS.items() if key in names]
        if owners:
            errors.add(ScenarioError(f"{P}.{key}: only allowed with motion = {owners[0]!r} (motion is {motion!r})"))
        else:
            errors.read(check_keys, {key: None}, P, COMMON_KEYS + own)
    errors.check()


def _motion_params(t, motion, sc):
    dim = sc["dim"]
    if motion == "linear":
        return {"velocity": read_vector(t, P, "velocity", dim, required=True)}
    if motion != "circular":
        return {}
    errors = Errors()
    center = errors.read(read_vector, t, P, "center", dim, required=True)
    omega = errors.read(read_float, t, P, "omega", required=True)
    errors.check()
    p0 = sc["target"]["position"]
    if np.hypot(p0[0] - center[0], p0[1] - center[1]) < MIN_RANGE:
        raise ScenarioError(
            f"{P}.center: the circle through target.position about it has zero radius; "
            "move the center away from the target's (x, y)"
        )
    return {"center": center, "omega": omega}


def _horizon(t, dt):
    errors = Errors()
    steps = errors.read(read_int, t, P, "steps", low=1, high=MAX_STEPS)
    duration = errors.read(read_float, t, P, "duration", low=0.0, low_open=True)
    errors.check()
    if steps is None and duration is None:
        raise ScenarioError(f"{P}.duration: required key is missing (give duration or steps)")
    if steps is None:
        steps = int(round(duration / dt))
        if steps < 1:
            raise ScenarioError(f"{P}.duration: {duration:g} is shorter than one dt = {dt:g}")
        if steps > MAX_STEPS:
            raise ScenarioError(f"{P}.duration: {duration:g} / dt = {steps} steps exceeds {MAX_STEPS}")
    if duration is not None and abs(steps * dt - duration) > 1e-9 * duration:
        raise ScenarioError(
            f"{P}.duration: {duration:g} is not steps x dt = {steps} x {dt:g}; "
            "give a whole number of dt steps"
        )
    return {"duration": steps * dt, "steps": steps}


def _initial_estimate(t, sc):
    est = read_vector(t, P, "initial_estimate", sc["dim"], default=sc["target"]["position"])
    for i, row in enumerate(sc["sensors"]["positions"]):
        if np.linalg.norm(np.subtract(row, est)) < MIN_RANGE:
            raise ScenarioError(
                f"{P}.initial_estimate: it is at sensor {i}; the range model has no derivative there")
    return tuple(est)


@dataclass(frozen=True)
class TrackingSpec:
    """The ``[tracking]`` table as the engines use it (numbers as arrays, the motion built)."""

    motion: object
    dt: float
    steps: int
    initial_estimate: np.ndarray
    initial_covariance: np.ndarray
    process_noise: float | np.ndarray
    gradient_steps: int
    compare_stationary: bool
    fusion: str = FUSIONS[0]
    consensus: str = CONSENSUS_DEFAULT
    process_model: str = PROCESS_MODELS[0]
    initial_velocity_covariance: np.ndarray | None = None
    #: The central filter's measurement update: ``"ekf"`` or ``"cubature"``.
    update: str = UPDATES[0]

    def filter_start(self):
        """Return the filters' initial state and covariance ``(x0, P0)``: the estimate's, with the
        constant-velocity model followed by a velocity 0 of ``initial_velocity_covariance``
        (:func:`consensus.tracking.process.start_state`)."""
        return start_state(self.initial_estimate, self.initial_covariance, self.initial_velocity_covariance,
                           self.process_model)


def tracking_spec(scenario):
    """Return the :class:`TrackingSpec` of a scenario, or None if it has no ``[tracking]``."""
    t = scenario.resolved.get(P)
    if t is None:
        return None
    params = {k: t[k] for k in MOTIONS[t["motion"]][1]}
    P0 = _matrix(t["initial_covariance"], scenario.dim)
    Pv = t.get("initial_velocity_covariance")
    return TrackingSpec(
        motion=make_motion(t["motion"], scenario.target, **params),
        dt=t["dt"],
        steps=t["steps"],
        initial_estimate=np.array(t["initial_estimate"], dtype=float),
        initial_covariance=P0,
        process_noise=t["process_noise"] if not isinstance(t["process_noise"], (tuple, list))
        else np.array(t["process_noise"], dtype=float),
        gradient_steps=t["gradient_steps_per_update"],
        compare_stationary=t["compare_stationary"],
        fusion=t.get("fusion", FUSIONS[0]),
        consensus=t.get("consensus", CONSENSUS_DEFAULT),
        process_model=t.get("process_model", PROCESS_MODELS[0]),
        initial_velocity_covariance=None if Pv is None else _matrix(Pv, scenario.dim),
        update=t.get("update", UPDATES[0]),
    )


def _matrix(cov, dim):
    return np.array(cov, dtype=float) if isinstance(cov, (tuple, list)) else cov * np.eye(dim)


def gradient_step_count(scenario):
    """Return the number of gradient steps a run takes.

    ``control.steps``, or with ``[tracking]`` ``tracking.steps x gradient_steps_per_update``
    (``control.steps`` is not used there).
    """
    t = scenario.resolved.get(P)
    if t is None:
        return scenario["control"]["steps"]
    return t["steps"] * t["gradient_steps_per_update"]
