"""Smoke test of the bare Zenoh consensus loop of benchmarks/ (correctness only, never timing).

Runs ``benchmarks/bare_loop.py`` as a subprocess (its own process group, killed in ``finally``)
with real zenoh: 4 agents on a cycle, 50 rounds through an embedded router.
"""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from consensus.network.graphs import build_graph, weight_matrix

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

from bare_worker import initial_state  # noqa: E402

N, ROUNDS, DIM, SEED = 4, 50, 3, 7


def _run_bare_loop():
    argv = [sys.executable, str(BENCHMARKS / "bare_loop.py"), "--n", str(N), "--graph", "cycle",
            "--rounds", str(ROUNDS), "--dim", str(DIM), "--seed", str(SEED), "--timeout", "5",
            "--report-state", "--json"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    if proc.returncode != 0:
        raise AssertionError(f"bare_loop.py exited {proc.returncode}: {err.strip()}")
    return json.loads(out.strip().splitlines()[-1])


def test_bare_loop_completes_and_agrees_with_in_process_consensus():
    report = _run_bare_loop()
    workers = sorted(report["workers"], key=lambda w: w["id"])
    assert [w["id"] for w in workers] == list(range(N))
    assert report["rounds"] == ROUNDS and all(w["rounds"] == ROUNDS for w in workers)
    assert report["rounds_per_s"] > 0 and report["startup_s"] > 0
    assert all(w["rss_mb"] > 0 for w in workers)

    x0 = np.array([initial_state(SEED, i, DIM) for i in range(N)])
    W = weight_matrix(build_graph("cycle", N, seed=SEED))
    expected = np.einsum("ij,jab->iab", np.linalg.matrix_power(W, ROUNDS), x0)
    got = np.array([w["x"] for w in workers])
    scale = np.abs(x0).max()
    # every agent holds W^R x(0), and (rho = 1/3 on a 4-cycle, 3^-50 ~ 1e-24) the average
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(got, np.broadcast_to(x0.mean(axis=0), got.shape), rtol=0,
                               atol=1e-12 * scale)
    # the starting states differ, so agreement is not trivial
    assert np.abs(x0 - x0.mean(axis=0)).max() > 0.1 * scale
