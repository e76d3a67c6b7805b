"""The pieces of an agent's step, timed in one process with hot caches: a table of microseconds.

The move with its finite check, ``phi`` and the next step's move (3-d); the finite check of
``G_hat_i``; a flow node's ``message`` and ``update`` with 2 neighbours; the flow payload packed
once and read twice; the monitor's measures of a step (``history_from_positions``, and
``fault_history`` with every sensor alive) at n = 10. Each figure is the best of ``--repeat``
timings of ``--number`` calls, which keeps the least disturbed one on a shared machine.

Usage::

    python benchmarks/round_pieces.py [--number 300] [--repeat 300]
    PYTHONPATH=/path/to/another/checkout python benchmarks/round_pieces.py   # the same pieces of another version
"""

import argparse
import os
import sys
import timeit

import numpy as np

from agents.agent.exits import check_finite
from agents.transport.flowcodec import FlowCodec
from consensus.estimators.base import Hood
from consensus.estimators.flow import FlowNode
from consensus.faults.measures import fault_history
from consensus.problem.law import Law, history_from_positions

N, STEPS = 10, 200


def pieces():
    """Return ``[(name, callable, calls per figure)]``: each callable does one piece."""
    law = Law(np.zeros(3), np.ones(N), h=0.002)
    local = law.local(0)
    s = (3.0, -4.0, 5.0)
    G_hat = [10.0 * v for v in local.phi(s)]

    def arithmetic():
        moved = local.move(s, G_hat)
        check_finite(0, 1, moved)
        local.phi(moved)
        local.move(moved, G_hat)

    hood = Hood(0, 1 / 3, (1, 9), (1 / 3, 1 / 3))
    node, other = FlowNode(list(local.phi(s))), [0.1 * v for v in local.phi(s)]

    def flow_round():
        node.message(0, hood)
        node.update(0, hood, [other, other])

    codec = FlowCodec(12345, 9)
    blocks = {1: list(G_hat), 9: list(G_hat)}
    raw = codec.pack(1, 5, 0, 2, blocks)

    def flow_payload():
        codec.pack(0, 5, 0, 2, blocks)
        codec.unpack(raw, 1, 5, 0, 9)
        codec.unpack(raw, 1, 5, 0, 9)

    rng = np.random.default_rng(0)
    positions = rng.standard_normal((STEPS, N, 3)) * 5
    estimates, alive = rng.standard_normal((STEPS, N, 3, 3)), np.ones((STEPS, N), dtype=bool)
    return [
        ("move, finite check, phi, the next move", arithmetic, 1),
        ("finite check of G_hat_i", lambda: check_finite(0, 1, s, G_hat), 1),
        ("flow node, message + update (2 neighbours)", flow_round, 1),
        ("flow payload, pack + 2 reads", flow_payload, 1),
        (f"measures of a step, n = {N} (history_from_positions)", lambda: history_from_positions(law, positions), STEPS),
        (f"measures of a step, n = {N} (fault_history)", lambda: fault_history(law, positions, estimates, alive), STEPS),
    ]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=300, help="calls per timing")
    parser.add_argument("--repeat", type=int, default=300, help="timings; the best is kept")
    opts = parser.parse_args(argv)
    print(f"Code from {os.path.dirname(os.path.dirname(sys.modules['agents'].__file__))}; "
          f"load average {os.getloadavg()[0]:.1f}\n")
    print("| piece | µs |")
    print("| --- | ---: |")
    for name, func, per in pieces():
        number = max(1, opts.number // per)
        repeat = opts.repeat if per == 1 else max(5, opts.repeat // 10)
        best = min(timeit.repeat(func, number=number, repeat=repeat)) / number / per * 1e6
        print(f"| {name} | {best:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
