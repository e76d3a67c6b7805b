"""One round of an estimator's per-sensor node on arrays, for the tests of its arithmetic."""

import numpy as np

from consensus.estimators.base import Hood
from consensus.estimators.dac import DacNode


def dac_round(x_i, w_ii, w, X, phi_new=None, phi_old=None):
    """Return sensor 0's ``x`` after one dac round (round 0 with ``phi_new``/``phi_old``), shaped as ``x_i``.

    ``w`` maps neighbour ids to weights, ``X`` holds the neighbours' states (indexable by id).
    """
    node = DacNode(np.ravel(x_i).tolist(), robust=False)
    ids = tuple(sorted(w))
    hood = Hood(0, float(w_ii), ids, tuple(float(w[j]) for j in ids))
    if phi_new is not None:
        node.inject(np.ravel(phi_new).tolist(), np.ravel(phi_old).tolist())
    node.update(0 if phi_new is not None else 1, hood, [np.ravel(X[j]).tolist() for j in ids])
    return np.array(node.x).reshape(np.shape(x_i))
