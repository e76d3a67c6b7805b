"""Pure mathematics of optimal range-only sensor placement.

Nothing in this package opens a socket, a file or a clock: every function maps
arrays to arrays, so that every engine (one process, or one process per sensor
over Zenoh) calls exactly the same arithmetic and the engines can be compared
number for number.
"""

from consensus.bounds import irregularity, lower_bound, optimality_error
from consensus.placement import (
    PlacementError,
    bearings,
    fisher_G,
    grad_V_I,
    pairwise_angles,
    V_I,
)
from consensus.potentials import Altitude, Ellipse, NoPotential, Potential

__all__ = [
    "Altitude",
    "Ellipse",
    "NoPotential",
    "PlacementError",
    "Potential",
    "V_I",
    "bearings",
    "fisher_G",
    "grad_V_I",
    "irregularity",
    "lower_bound",
    "optimality_error",
    "pairwise_angles",
]
