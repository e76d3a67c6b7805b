"""What :func:`agents.run` returns: a :class:`Run`, its arrays, its summary and its all-to-all baseline."""

import numpy as np

from agents.results.settle import settled_step

__all__ = ["Run", "Trajectory", "settled_step"]


def _array(history, name, shape):
    """Return ``history.<name>`` as a float array (an empty one of ``shape`` when there is no history)."""
    if history is None:
        return np.empty(shape)
    return np.asarray(getattr(history, name), dtype=float)


class Trajectory:
    """The path of one law: positions and optimality error per step.

    Attributes
    ----------
    positions : ndarray, shape (K + 1, n, d)
        The placement after each step, 0 the initial one (with ``[output] every``, only
        the stored steps, as in ``trajectory.npz``).
    optimality_error : ndarray, shape (K + 1,)
        ``||G||^2`` minus its lower bound, every step.
    """

    def __init__(self, history, n, dim):
        self.positions = _array(history, "positions", (0, n, dim))
        self.optimality_error = _array(history, "optimality_error", (0,))

    def steps_to(self, tol):
        """Return the first step from which the optimality error stays at or below ``tol``, or None."""
        return settled_step(self.optimality_error, tol)


class Run(Trajectory):
    """One run of a scenario on one engine, as :func:`agents.run` returns it.

    Attributes
    ----------
    status : str
        ``"completed"`` or ``"failed"`` (summary.json's ``status``).
    reason : str
        Why the run did not complete ("" when it did).
    summary : dict
        What ``summary.json`` holds (without ``files`` when no folder was written).
    positions, optimality_error : ndarray
        See :class:`Trajectory`.
    consensus_error : ndarray, shape (K + 1,), or None
        ``max_i ||G_hat_i - G||_F / ||G||_F`` per step (rows as ``positions``); None for an
        all-to-all run.
    baseline : Trajectory
        The all-to-all law from the same initial placement.
    folder : pathlib.Path or None
        The results folder, when one was written.
    scenario : scenarios.Scenario
        The resolved scenario as run.
    engine : str
    result : agents.results.runresult.RunResult
        What the engine handed back.
    """

    def __init__(self, result, *, summary, consensus_error, folder):
        n, dim = result.scenario.n, result.scenario.dim
        super().__init__(result.swarm, n, dim)
        self.result, self.scenario, self.engine = result, result.scenario, result.engine
        self.status, self.reason = summary["status"], summary["reason"]
        self.summary = summary
        self.consensus_error = None if consensus_error is None else np.asarray(consensus_error, dtype=float)
        self.baseline = Trajectory(result.baseline, n, dim)
        self.folder = folder

    @property
    def ok(self):
        """Return True when the run completed."""
        return self.status == "completed"

    def __repr__(self):
        end = "" if self.ok else f", reason={self.reason!r}"
        return (f"<Run {self.scenario.name} on {self.engine}: {self.status}, "
                f"{self.summary['steps']} steps{end}>")
