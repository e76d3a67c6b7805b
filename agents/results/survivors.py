"""Runs with faults in the results: the survivors' ``final`` block and ``recovered_step``.

A run that survives departures has a :class:`~consensus.faults.runs.FaultHistory`: its
measures (objective, optimality error, V_E, consensus error) are over the sensors
alive at each step. ``final`` then describes the survivors: their number and ids,
their k0 and lower bound (the bound for *their* weights), their positions and angles.
"""

import numpy as np

from agents.results.angles import angle_fields
from consensus.faults.runs import survivor_bound

__all__ = ["RECOVERED", "describe_faults", "describe_survivors", "recovered_step"]

#: Consensus error below which the survivors count as having recovered from a departure.
RECOVERED = 1e-6


def describe_survivors(final, history, scenario):
    """Turn a ``final`` block into the survivors' one (in place); return it."""
    alive = np.asarray(history.alive[-1], dtype=bool)
    idx = np.flatnonzero(alive)
    k0, bound = survivor_bound(scenario.c[idx], scenario.dim)
    s = np.asarray(history.positions[-1])[idx]
    final.update({"n": int(len(idx)), "survivors": idx.tolist(), "k0": k0, "lower_bound": bound, "positions": s})
    final.update(angle_fields(s, scenario.target))
    return final


def describe_faults(summary, history, scenario, consensus):
    """Make ``summary["final"]`` the survivors'; add ``recovered_step`` to its ``faults`` block."""
    describe_survivors(summary["final"], history, scenario)
    block = summary.get("faults")
    if block is not None and block.get("departed"):
        # After the last departure or rejoin (a rejoiner disturbs the consensus too).
        after = max(entry["step"] for entry in [*block["departed"], *block.get("rejoined", ())])
        block["recovered_step"] = recovered_step(consensus, after)
    return summary


def recovered_step(consensus, after):
    """Return the first step from ``after`` on whose consensus error stays below RECOVERED, or None."""
    if consensus is None or after is None or after >= len(consensus):
        return None
    tail = np.asarray(consensus[after:], dtype=float)
    bad = np.flatnonzero(~(tail < RECOVERED))
    if bad.size == 0:
        return int(after)
    return None if bad[-1] == len(tail) - 1 else int(after + bad[-1] + 1)
