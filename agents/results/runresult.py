"""What an engine hands back: one run, its all-to-all baseline and how it ended."""

from dataclasses import dataclass, field

__all__ = ["RunResult", "STATUSES", "TrackingRunResult", "rate_timing"]

#: How a run ended; anything but "completed" still writes a readable results folder.
STATUSES = ("completed", "failed", "interrupted")


@dataclass
class RunResult:
    """The outcome of one run, from any engine.

    Attributes
    ----------
    scenario : scenarios.Scenario
        The resolved scenario as run.
    engine : str
        ``"reference"`` or ``"processes"``.
    swarm : consensus.problem.law.History
        The run itself: the distributed law over ``[network]`` (``G_hat`` set), or the
        all-to-all law when the scenario has no ``[network]`` (``G_hat`` None). For a
        failed or interrupted run, the steps that were completed.
    baseline : consensus.problem.law.History
        The all-to-all law from the same initial placement.
    status : str
        One of :data:`STATUSES`.
    reason : str
        What happened, when the status is not "completed".
    timing : dict
        At least ``wall_s`` and ``rounds_per_s``.
    extra : dict
        Further summary blocks (e.g. ``faults``, ``tracking``, ``messages``).
    logs : dict
        ``{file name: text}`` written under ``logs/`` of the results folder (the
        processes' stderr of a failed run: ``agent-3.log``, ``monitor.log``).
    """

    scenario: object
    engine: str
    swarm: object
    baseline: object
    status: str = "completed"
    reason: str = ""
    timing: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    logs: dict = field(default_factory=dict)


@dataclass
class TrackingRunResult(RunResult):
    """A :class:`RunResult` that also carries the tracking records.

    Attributes
    ----------
    records : dict
        ``"moving"``, ``"all_to_all"`` and ``"stationary"`` ->
        :class:`consensus.tracking.central.TrackingRecord` (``stationary`` may be absent).
    """

    records: dict = field(default_factory=dict)


def rate_timing(scenario, steps, wall_s):
    """Return ``{"wall_s", "rounds_per_s"}`` of ``steps`` gradient steps that took ``wall_s``.

    The rate counts consensus rounds (``steps x rounds_per_step``) per second, or steps per
    second for the all-to-all law; None when nothing ran or no time passed.
    """
    rounds = steps if scenario.all_to_all else steps * scenario["network"]["rounds_per_step"]
    return {"wall_s": wall_s, "rounds_per_s": rounds / wall_s if rounds and wall_s > 0 else None}
