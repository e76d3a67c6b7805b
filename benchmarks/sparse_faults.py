"""Event-triggered and compressed rounds under faults: steps to 1e-6 and bytes, with and without loss.

    python benchmarks/sparse_faults.py [steps]

On ``faults-cycle10-kill`` (a ring of ten in 3D, four rounds a step), reference engine, for
periodic flow, ``trigger = 1e-4`` and ``trigger = 1e-4`` with ``compress = "float16"``: with
no crash and with the crash of agent 4 at step 150, each with ``faults.loss`` 0 and 0.1.
Prints the step from which the (survivors') optimality error stays below 1e-6, the final
error, ``network.bytes_sent`` and the messages lost. Counts, not timing: the numbers do not
depend on the machine's load.
"""

import sys

import numpy as np

from agents.engines.reference import run_reference
from scenarios import load_scenario

SETTINGS = {"flow": [], "trigger 1e-4": ["network.trigger=1e-4"],
            "trigger 1e-4 float16": ["network.trigger=1e-4", "network.compress=\"float16\""]}
CRASHES = {"no crash": "[]", "kill 4 at 150": "[{agent = 4, step = 150, mode = \"kill\"}]"}


def settled(errors, tol=1e-6):
    """Return the step from which ``|errors|`` stays below ``tol``, or None."""
    above = np.flatnonzero(np.abs(errors) >= tol)
    start = int(above[-1]) + 1 if len(above) else 0
    return start if start < len(errors) else None


def main(steps):
    print(f"faults-cycle10-kill, {steps} steps, reference engine")
    print(f"{'setting':22s} {'crash':14s} {'loss':>5s} {'1e-6 from':>9s} {'final':>9s} {'bytes':>10s} {'lost':>6s}")
    for name, setting in SETTINGS.items():
        for crash, crashes in CRASHES.items():
            for loss in (0.0, 0.1):
                sc = load_scenario("faults-cycle10-kill", [f"control.steps={steps}", f"faults.crashes={crashes}",
                                                           f"faults.loss={loss}", *setting])
                r = run_reference(sc).swarm
                at = settled(r.optimality_error)
                print(f"{name:22s} {crash:14s} {loss:5.2f} {at if at is not None else '-':>9} "
                      f"{r.optimality_error[-1]:9.1e} {int(r.bytes_sent[-1]):10d} {r.lost:6d}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 700)
