"""Pure mathematics of optimal range-only sensor placement, and the runners built on it.

Nothing in this package opens a socket, a file or a clock: every function maps
arrays to arrays, so that every engine (one process, or one process per sensor
over Zenoh) calls exactly the same arithmetic and the engines can be compared
number for number.

The names below are the package's front; each is imported on first use (PEP 562), so
``import consensus.local`` in an agent process stays light (no networkx, scipy or
filterpy until something asks for them).

>>> import consensus
>>> law = consensus.Law(p=[0.0, 0.0], c=[1.0, 1.0])
>>> history = consensus.run_all_to_all(law, [[1.0, 0.0], [1.0, 0.5]], 200, tolerance=1e-9)
>>> bool(history.optimality_error[-1] < 1e-9)
True
"""

import importlib

#: Public name -> the module that defines it.
_EXPORTS = {
    # placement and bounds (Section II, Theorems 1 and 2)
    "PlacementError": "placement", "V_I": "placement", "bearings": "placement", "fisher_G": "placement",
    "grad_V_I": "placement", "grad_V_I_one": "placement", "local_term": "placement",
    "pairwise_angles": "placement",
    "irregularity": "bounds", "lower_bound": "bounds", "optimality_error": "bounds",
    # external potentials (eqs. 12-15)
    "Altitude": "potentials", "Ellipse": "potentials", "NoPotential": "potentials", "Potential": "potentials",
    # the gradient law (eq. 8) and the all-to-all runner
    "Law": "law", "History": "law", "euler_step": "law", "rk4_step": "law", "run_all_to_all": "law",
    "history_from_positions": "law",
    # graphs and weights
    "GraphError": "graphs", "build_graph": "graphs", "graph_edges": "graphs", "local_weights": "graphs",
    "weight_matrix": "graphs", "rho": "graphs",
    # distributed estimators (Remark 1): dac, flow, faults
    "run_distributed": "dac", "run_with_faults": "faults", "FaultHistory": "faults",
    "loss_draw": "flow",
    # tracking (Algorithm 1) and the consensus filter
    "ekf_predict": "ekf", "ekf_update": "ekf", "ekf_step": "ekf", "nees": "ekf",
    "make_motion": "motion", "measure_range": "ranging", "noise_stream": "ranging",
    "run_tracking": "tracking", "TrackingRecord": "tracking", "AllToAll": "tracking", "Dac": "tracking",
    "Still": "tracking",
    "run_consensus_tracking": "consensus_tracking", "consensus_metrics": "fusion_metrics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'consensus' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"consensus.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
