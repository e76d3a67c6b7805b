"""Pure mathematics of optimal range-only sensor placement, and the runners built on it.

Nothing in this package opens a socket, a file or a clock: every function maps
arrays to arrays, so that every engine (one process, or one process per sensor
over Zenoh) calls exactly the same arithmetic and the engines can be compared
number for number.

The names below are the package's front; each is imported on first use (PEP 562), so
``import consensus.problem.local`` in an agent process stays light (no networkx, scipy or
filterpy until something asks for them).

>>> import consensus
>>> law = consensus.Law(p=[0.0, 0.0], c=[1.0, 1.0])
>>> history = consensus.run_all_to_all(law, [[1.0, 0.0], [1.0, 0.5]], 200, tolerance=1e-9)
>>> bool(history.optimality_error[-1] < 1e-9)
True
"""

from consensus.lazy import lazy_front

#: Public name -> the module that defines it.
_EXPORTS = {
    # placement and bounds (Section II, Theorems 1 and 2)
    "PlacementError": "problem.placement", "V_I": "problem.placement", "bearings": "problem.placement", "fisher_G": "problem.placement",
    "grad_V_I": "problem.placement", "grad_V_I_one": "problem.placement", "local_term": "problem.placement",
    "pairwise_angles": "problem.placement",
    "irregularity": "problem.bounds", "lower_bound": "problem.bounds", "optimality_error": "problem.bounds",
    # external potentials (eqs. 12-15)
    "Altitude": "problem.potentials", "Ellipse": "problem.potentials", "NoPotential": "problem.potentials", "Potential": "problem.potentials",
    # the gradient law (eq. 8) and the all-to-all runner
    "Law": "problem.law", "History": "problem.law", "euler_step": "problem.law", "rk4_step": "problem.law", "run_all_to_all": "problem.law",
    "history_from_positions": "problem.law",
    # graphs and weights
    "GraphError": "network.graphs", "build_graph": "network.graphs", "graph_edges": "network.graphs", "local_weights": "network.graphs",
    "weight_matrix": "network.graphs", "rho": "network.graphs",
    # distributed estimators (Remark 1): dac, flow, faults
    "run_distributed": "estimators.dac", "run_with_faults": "faults.runs", "FaultHistory": "faults.runs",
    "loss_draw": "faults.loss",
    # tracking (Algorithm 1) and the consensus filter
    "ekf_predict": "tracking.ekf", "ekf_update": "tracking.ekf", "ekf_step": "tracking.ekf", "nees": "tracking.ekf",
    "cubature_update": "tracking.cubature",
    "make_motion": "tracking.motion", "measure_range": "tracking.ranging", "noise_stream": "tracking.ranging",
    "run_tracking": "tracking.central", "TrackingRecord": "tracking.central", "AllToAll": "tracking.central", "Dac": "tracking.central",
    "Still": "tracking.central",
    "run_consensus_tracking": "tracking.fusion", "consensus_metrics": "tracking.metrics",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_front(__name__, {name: f".{module}" for name, module in _EXPORTS.items()}, globals())
