"""The numbers of a run, as the blocks of ``summary.json`` and the columns of ``timeseries.csv``.

Everything here is computed from a :class:`~agents.results.runresult.RunResult` and its scenario,
so every engine gets the same summary for the same trajectories.
"""

import math

import numpy as np

from agents.results.settle import settled_step
from agents.results.survivors import describe_faults
from consensus.problem.bounds import irregularity, lower_bound
from consensus.problem.law import consensus_errors_of
from agents.results.angles import angle_fields
from consensus.estimators.registry import get as get_estimator
from consensus.network.graphs import edges_of
from consensus.network.fitted_weights import fitted_weights
from consensus.problem.separation import run_separations
from consensus.network.spectral import graph_rho

__all__ = [
    "CONVERGED",
    "TIMESERIES_HEADER",
    "build_summary",
    "consensus_errors",
    "jsonable",
    "link_fields",
    "network_block",
    "sorted_edges",
    "settled_steps_to",
    "steps_to",
    "timeseries_rows",
    "traffic_fields",
]

#: The optimality error that counts as converged for ``steps_to_1e-6``.
CONVERGED = 1e-6
#: Up to this many edges ``network.edges`` lists them; above, it is None and the list is
#: ``edges`` in trajectory.npz (``network.edge_count`` always says how many).
EDGES_LISTED_MAX = 5000

#: Top-level keys of summary.json that ``RunResult.extra`` must not replace.
STANDARD_KEYS = (
    "scenario", "description", "engine", "status", "reason", "dim", "n", "k0",
    "lower_bound", "target", "steps", "steps_to_1e-6", "settled_steps_to_1e-6", "initial", "final",
    "min_separation", "network",
    "baseline", "timing", "files", "plot_errors", "plots_skipped",
)


def _length(history):
    return 0 if history is None else len(history.objective)  # every step, whatever rows are stored


def steps_to(history, threshold=CONVERGED):
    """Return the first step whose optimality error is below ``threshold``, or None."""
    if _length(history) == 0:
        return None
    below = np.flatnonzero(np.asarray(history.optimality_error) < threshold)
    return int(below[0]) if below.size else None


def settled_steps_to(history, threshold=CONVERGED):
    """Return the step from which the optimality error stays at or below ``threshold`` to the end, or None.

    :func:`agents.results.settle.settled_step` of the history's optimality error: unlike
    :func:`steps_to` (the first crossing) a fault that throws the error back up undoes it.
    """
    return None if _length(history) == 0 else settled_step(history.optimality_error, threshold)


def consensus_errors(history, law):
    """Return ``max_i ||G_hat_i - G||_F / ||G||_F`` per step, shape (K + 1,), or None.

    None when the history has no estimates (the all-to-all law). Steps whose placement
    has no bearings (a sensor at the target, non-finite positions) give NaN.
    """
    if history is None or history.G_hat is None:
        return None
    if getattr(history, "consensus_error", None) is not None:  # measured (an engine, the survivors, history_from_positions)
        return np.asarray(history.consensus_error, dtype=float)
    positions = history.positions[:len(history.G_hat)]
    return consensus_errors_of(*law.G_of(positions), history.G_hat)  # law.G of every step, its bits


def _measures(history, k, consensus=None):
    """Return the ``{objective, optimality_error, constraint_residual}`` block of step k."""
    block = {
        "objective": history.objective[k],
        "optimality_error": history.optimality_error[k],
        "constraint_residual": history.constraint_residual[k],
    }
    if consensus is not None:
        block["consensus_error"] = consensus
    return block


def _final(history, p, consensus):
    """Return the ``final`` block of a history (None when it has no step at all)."""
    if _length(history) == 0:
        return None
    block = _measures(history, -1)
    s = np.asarray(history.positions[-1])
    block["positions"] = s
    block.update(angle_fields(s, p))
    block["consensus_error"] = None if consensus is None else consensus[-1]
    return block


def sorted_edges(graph):
    """Return the graph's edges ``(i, j)``, ``i < j``, sorted, as an int array of shape (m, 2)."""
    edges = np.sort(np.array(list(graph.edges), dtype=np.int64).reshape(-1, 2), axis=1)
    return edges[np.lexsort((edges[:, 1], edges[:, 0]))]


def network_block(scenario):
    """Return the ``network`` block (graph, edges, rho, rounds_per_step, ...) or None."""
    if scenario.all_to_all:
        return None
    net = scenario["network"]
    graph = scenario.graph()
    edges = sorted_edges(graph)
    block = {
        "graph": net["graph"],
        "edges": edges.tolist() if len(edges) <= EDGES_LISTED_MAX else None,
        "edge_count": len(edges),
        "rho": graph_rho(graph, kind=net["weights"]),
        "rounds_per_step": net["rounds_per_step"],
        "weights": net["weights"],
        "estimator": net["estimator"],
        "trigger": net.get("trigger", 0.0),
        "compress": net.get("compress", "none"),
        "error_feedback": net.get("error_feedback", True),
        "trigger_initial": net.get("trigger_initial", 0.0),
        "trigger_decay": net.get("trigger_decay", 0.0),
        "deadband": net.get("deadband", 0.0),
    }
    block.update(_faster_fields(net, graph))
    return block


def _faster_fields(net, graph):
    """Return the network fields of the faster estimators and weights (see docs/estimators.md, "Faster consensus")."""
    out = {}
    if net["weights"] == "optimal":
        message = fitted_weights(edges_of(graph), graph.number_of_nodes()).message
        if message:
            out["weights_message"] = message
    out.update(get_estimator(net["estimator"]).summary_fields(net))
    return out


_UNSET = object()


def build_summary(result, *, consensus=_UNSET):
    """Return the summary of a run as a plain dict (docs/results.md), JSON-ready.

    ``result.extra`` blocks are merged in at the top level; an extra block that would
    replace a standard key is an error. ``consensus`` may pass in the
    :func:`consensus_errors` of the swarm when they are already known.
    """
    sc = result.scenario
    law = sc.law()
    swarm, baseline = result.swarm, result.baseline
    if consensus is _UNSET:
        consensus = consensus_errors(swarm, law)
    summary = {
        "scenario": sc.name,
        "description": sc.resolved.get("description", ""),
        "engine": result.engine,
        "status": result.status,
        "reason": result.reason,
        "dim": sc.dim,
        "n": sc.n,
        "k0": irregularity(sc.c, sc.dim),
        "lower_bound": lower_bound(sc.c, sc.dim),
        "target": sc.target,
        "steps": max(_length(swarm) - 1, 0),
        # A failed run is never counted as converged (a diverging one passes below 1e-6).
        "steps_to_1e-6": None if result.status == "failed" else steps_to(swarm),
        "settled_steps_to_1e-6": None if result.status == "failed" else settled_steps_to(swarm),
        "initial": _measures(swarm, 0) if _length(swarm) else None,
        "final": _final(swarm, law.p, consensus),
        "min_separation": None,
        "network": network_block(sc),
        "baseline": {
            "steps": max(_length(baseline) - 1, 0),
            "steps_to_1e-6": steps_to(baseline),
            "settled_steps_to_1e-6": settled_steps_to(baseline),
            "final": _final(baseline, law.p, None),
        },
        "timing": dict(result.timing),
    }
    if summary["final"] is not None:  # the smallest distance between two live sensors, over the run and at its end
        separations = run_separations(swarm)
        summary["min_separation"], summary["final"]["min_separation"] = float(np.min(separations)), separations[-1]
    if summary["network"] is not None:
        summary["network"].update(traffic_fields(swarm, summary["settled_steps_to_1e-6"]))
        summary["network"].update(link_fields(swarm))
    for key, block in result.extra.items():
        if key in STANDARD_KEYS:
            raise ValueError(f"RunResult.extra[{key!r}] would replace a standard summary key")
        summary[key] = block
    if getattr(swarm, "alive", None) is not None and summary["final"] is not None:
        describe_faults(summary, swarm, sc, consensus)
    return jsonable(summary)


def link_fields(history):
    """Return ``links`` ("fixed", or "range" with ``edge_changes``, ``edges_min``, ``edges_max``) of a run."""
    links = getattr(history, "links", None)
    return {"links": "fixed"} if links is None else links.summary_fields()


def traffic_fields(history, settled):
    """Return ``messages_sent``, ``bytes_sent`` and ``bytes_to_1e-6`` of a run (None where not counted).

    ``bytes_to_1e-6`` is what had been sent by the step from which the optimality error
    stays below 1e-6 (``settled``, the ``settled_steps_to_1e-6``), or None.
    """
    sent, bytes_sent = getattr(history, "messages_sent", None), getattr(history, "bytes_sent", None)
    if sent is None or bytes_sent is None or not len(bytes_sent):
        return {"messages_sent": None, "bytes_sent": None, "bytes_to_1e-6": None}
    return {"messages_sent": int(sent[-1]), "bytes_sent": int(bytes_sent[-1]),
            "bytes_to_1e-6": None if settled is None else int(bytes_sent[settled])}


#: The columns of ``timeseries.csv`` before ``bytes`` (a run with faults adds ``n_alive`` after it).
TIMESERIES_HEADER = ["step", "objective", "optimality_error", "constraint_residual",
                     "consensus_error", "baseline_optimality_error"]


def timeseries_rows(result, *, consensus=_UNSET):
    """Return the header and the per-step rows of ``timeseries.csv``.

    One row per step of the swarm; a cell is None where the value does not apply
    (no estimates in an all-to-all run, a baseline shorter than the swarm). ``bytes`` is
    what the sensors had put on the wire by the end of the step (round messages,
    headers included).
    """
    header = list(TIMESERIES_HEADER)
    swarm, baseline = result.swarm, result.baseline
    alive = getattr(swarm, "alive", None)  # a run with faults: how many sensors each step had
    header.append("bytes")
    if alive is not None:
        header.append("n_alive")
        n_alive = np.asarray(alive, dtype=bool).sum(axis=1).tolist()  # every step's count at once
    links = getattr(swarm, "links", None)  # a range run: how many links each step had
    if links is not None:
        header.append("edges")
        edges = links.counts()
    if consensus is _UNSET:
        consensus = consensus_errors(swarm, result.scenario.law())
    bytes_sent = getattr(swarm, "bytes_sent", None)
    n_base = _length(baseline)
    K = _length(swarm)
    # Each column as Python numbers at once (tolist: the same doubles and integers).
    columns = [np.asarray(getattr(swarm, name)[:K], dtype=float).tolist() if K else []
               for name in ("objective", "optimality_error", "constraint_residual")]
    cons = [None] * K if consensus is None else np.asarray(consensus[:K], dtype=float).tolist()
    base = np.asarray(baseline.optimality_error[:min(n_base, K)], dtype=float).tolist() if n_base else []
    sent = [] if bytes_sent is None else np.asarray(bytes_sent[:K]).astype(np.int64).tolist()
    rows = []
    for k in range(K):
        rows.append([
            k, columns[0][k], columns[1][k], columns[2][k], cons[k],
            base[k] if k < len(base) else None,
            sent[k] if k < len(sent) else None,
        ])
        if alive is not None:
            rows[-1].append(n_alive[k])
        if links is not None:
            rows[-1].append(int(edges[k]) if k < len(edges) else None)
    return header, rows


def jsonable(value):
    """Return ``value`` as plain JSON types: arrays as lists, NaN and infinities as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value
