"""Runs with faults in the results: the survivors' ``final`` block, the reference engine's
fault runs and its ``faults`` block.

A run that survives departures has a :class:`~consensus.faults.FaultHistory`: its
measures (objective, optimality error, V_E, consensus error) are over the sensors
alive at each step. ``final`` then describes the survivors: their number and ids,
their k0 and lower bound (the bound for *their* weights), their positions and angles.
"""

import numpy as np

from consensus.faults import run_with_faults, survivor_bound
from consensus.placement import PlacementError, pairwise_angles

__all__ = ["describe_faults", "describe_survivors", "faults_of", "recovered_step", "reference_faults_block",
           "run_faulty", "run_flow"]

#: Consensus error below which the survivors count as having recovered from a departure.
RECOVERED = 1e-6


def describe_survivors(final, history, scenario):
    """Turn a ``final`` block into the survivors' one (in place); return it."""
    alive = np.asarray(history.alive[-1], dtype=bool)
    idx = np.flatnonzero(alive)
    k0, bound = survivor_bound(scenario.c[idx], scenario.dim)
    s = np.asarray(history.positions[-1])[idx]
    final.update({"n": int(len(idx)), "survivors": idx.tolist(), "k0": k0, "lower_bound": bound, "positions": s})
    try:
        final["angles_deg"] = pairwise_angles(s, scenario.target) if np.isfinite(s).all() else None
    except PlacementError:
        final["angles_deg"] = None
    return final


def describe_faults(summary, history, scenario, consensus):
    """Make ``summary["final"]`` the survivors'; add ``recovered_step`` to its ``faults`` block."""
    describe_survivors(summary["final"], history, scenario)
    block = summary.get("faults")
    if block is not None and block.get("departed"):
        after = max(entry["step"] for entry in block["departed"])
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


def faults_of(scenario):
    """Return the resolved ``[faults]`` table (the defaults when there is none)."""
    return scenario.resolved.get("faults", {"crashes": [], "stalls": [], "loss": 0.0, "delay_s": 0.0})


def run_flow(law, s0, graph, steps, *, rounds_per_step=1, weights="metropolis", tolerance=0.0):
    """Run estimator "flow" without faults (the signature of :func:`consensus.dac.run_distributed`)."""
    return run_with_faults(law, s0, graph, steps, rounds_per_step=rounds_per_step, estimator="flow",
                           tolerance=tolerance)


def run_faulty(scenario, law):
    """Run the scenario's ``[faults]`` in one process: crashes are departures at their step.

    Stalls have no meaning in one process (nobody waits); a scenario with stalls is run
    as if they were not there, and the ``faults`` block says so.
    """
    net, ctl, faults = scenario["network"], scenario["control"], faults_of(scenario)
    departures = {c["agent"]: c["step"] for c in faults["crashes"]}
    return run_with_faults(law, scenario.positions, scenario.graph(), ctl["steps"],
                           rounds_per_step=net["rounds_per_step"], estimator=net["estimator"],
                           departures=departures, loss=faults["loss"], seed=scenario.seed,
                           tolerance=ctl["tolerance"])


def reference_faults_block(scenario, history):
    """Return the ``faults`` block of a reference run (departures at their scheduled step)."""
    faults = faults_of(scenario)
    ran = history.steps
    departed = [{"agent": c["agent"], "cause": c["mode"], "step": c["step"] + 1, "last_step": c["step"],
                 "detection_s": 0.0, "silence_s": 0.0} for c in sorted(faults["crashes"], key=lambda c: c["step"])
                if c["step"] < ran]
    survivors = np.flatnonzero(history.alive[-1]).tolist()
    return {
        "survives_departures": True,
        "injected": {k: faults.get(k) for k in ("crashes", "stalls", "loss", "delay_s")},
        "departed": departed,
        "survivors": survivors,
        "dropped": {"lost": int(getattr(history, "lost", 0))},
        "note": "reference engine: departures take effect at their scheduled step; stalls are not simulated"
                if faults["stalls"] else "reference engine: departures take effect at their scheduled step",
    }
