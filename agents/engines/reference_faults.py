"""The reference engine's runs with ``[faults]``, and the ``faults`` block.

:func:`consensus.faults.runs.run_with_faults` simulates in one process what the agent
processes do: crashes are departures at their scheduled step, lost messages are the
same stateless draws. ``restart_after_s`` (a rejoin after so many seconds) has no meaning
in one process: the reference engine leaves such a sensor out, and the ``faults`` block
says so; :func:`run_recorded` replays a processes run's departures and rejoins at the
steps its monitor recorded.
"""

import numpy as np

from agents.plan import faults_of
from consensus.faults.runs import run_with_faults

__all__ = ["reference_faults_block", "run_faulty", "run_recorded"]


def run_faulty(scenario, law, *, run=run_with_faults, **extra):
    """Run the scenario's ``[faults]`` in one process: crashes are departures at their step.

    ``run`` has the signature of :func:`consensus.faults.runs.run_with_faults` (the vectorized
    engine passes its own, with ``extra`` keywords).

    Stalls have no meaning in one process (nobody waits); a scenario with stalls is run
    as if they were not there, and the ``faults`` block says so.
    """
    net, ctl, faults = scenario["network"], scenario["control"], faults_of(scenario)
    departures = {c["agent"]: c["step"] for c in faults["crashes"]}
    if scenario.links == "range":
        extra["links"] = scenario.range_links()
    return run(law, scenario.positions, scenario.graph(), ctl["steps"],
               rounds_per_step=net["rounds_per_step"], estimator=net["estimator"],
               departures=departures, loss=faults["loss"], seed=scenario.seed,
               tolerance=ctl["tolerance"], **extra)


def run_recorded(scenario, departures, rejoins):
    """Run the scenario in one process with departures and rejoins at the given steps.

    ``departures``: sensor -> its last step in the run (``faults.departed[].last_step``: it
    takes no part in the gradient step that follows); ``rejoins``: sensor -> the step it is
    back at (``faults.rejoined[].step``).
    """
    net, faults = scenario["network"], faults_of(scenario)
    return run_with_faults(scenario.law(), scenario.positions, scenario.graph(), scenario["control"]["steps"],
                           rounds_per_step=net["rounds_per_step"], estimator=net["estimator"],
                           departures=departures, rejoins=rejoins, loss=faults["loss"], seed=scenario.seed)


def reference_faults_block(scenario, history):
    """Return the ``faults`` block of a reference run (departures at their scheduled step)."""
    faults = faults_of(scenario)
    ran = history.steps
    departed = [{"agent": c["agent"], "cause": c["mode"], "step": c["step"] + 1, "last_step": c["step"],
                 "detection_s": 0.0, "silence_s": 0.0} for c in sorted(faults["crashes"], key=lambda c: c["step"])
                if c["step"] < ran]
    survivors = np.flatnonzero(history.alive[-1]).tolist()
    note = "reference engine: departures take effect at their scheduled step"
    if faults["stalls"]:
        note += "; stalls are not simulated"
    if any("restart_after_s" in c for c in faults["crashes"]):
        note += "; restart_after_s is carried out on the processes engine only (no rejoin here)"
    return {
        "survives_departures": True,
        "injected": {k: faults.get(k) for k in ("crashes", "stalls", "loss", "delay_s")},
        "departed": departed,
        "survivors": survivors,
        "dropped": {"lost": int(getattr(history, "lost", 0))},
        "note": note,
    }
