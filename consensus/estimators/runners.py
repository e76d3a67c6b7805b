"""The distributed estimators of G_hat that run in one process, by ``network.estimator``.

Every runner has the signature of :func:`consensus.estimators.dac.run_distributed`,
``run(law, s0, graph, steps, **options)``, with the options that
:func:`estimator_options` reads from a resolved ``[network]`` table, and returns a
:class:`~consensus.problem.law.History` with ``G_hat``. (Estimator ``"flow"`` and runs with
``[faults]`` go through :func:`consensus.faults.runs.run_with_faults`.)

What one consensus round puts on the wire, per sensor and neighbour: ``x_i``, d * d
float64 (72 bytes in 3D, 32 in 2D), for all three; ``"accelerated"`` keeps its second
register at home, ``"finite_time"`` sends the same payload in each of its K rounds.
"""

from consensus.estimators.accelerated import run_accelerated
from consensus.estimators.dac import run_distributed
from consensus.estimators.finite_time import run_finite_time

__all__ = ["RUNNERS", "estimator_options", "run_estimator"]

#: ``network.estimator`` -> the function that runs that distributed law in one process.
RUNNERS = {"dac": run_distributed, "accelerated": run_accelerated, "finite_time": run_finite_time}


def estimator_options(net: dict) -> dict:
    """Return the keyword options of ``RUNNERS[net["estimator"]]`` from a resolved ``[network]``.

    Examples
    --------
    >>> estimator_options({"estimator": "accelerated", "weights": "optimal", "rounds_per_step": 1,
    ...                    "momentum": 0.25})
    {'rounds_per_step': 1, 'weights': 'optimal', 'momentum': 0.25}
    """
    out = {"rounds_per_step": net["rounds_per_step"], "weights": net["weights"]}
    if net["estimator"] == "accelerated":
        out["momentum"] = net.get("momentum")
    return out


def run_estimator(law, s0, graph, steps: int, net: dict, *, tolerance: float = 0.0):
    """Return the History of the estimator ``net["estimator"]`` with the table's options."""
    run = RUNNERS.get(net["estimator"])
    if run is None:
        raise ValueError(f"network.estimator: {net['estimator']!r} has no one-process runner here "
                         f"(expected one of: {', '.join(RUNNERS)})")
    return run(law, s0, graph, steps, tolerance=tolerance, **estimator_options(net))
