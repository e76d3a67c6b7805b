"""A 100,000-sensor cycle through ``swarm run --engine vectorized``: 20 steps, its results folder, bounded CPU and memory."""

import json
import subprocess
import sys

import numpy as np
import pytest

SCENARIO = """
name = "cycle-100k"
description = "100,000 sensors drawn in a box around the target, on a cycle"
dim = 3
seed = 0

[target]
position = [0.0, 0.0, 0.0]

[sensors]
n = 100000
box = [[-10.0, 10.0], [-10.0, 10.0], [-10.0, 10.0]]
sigmas = 1.0

[control]
step = 1e-7
steps = 20

[network]
graph = "cycle"
estimator = "dac"
"""

#: Runs ``swarm run`` (the console script's entry point) in a child and reports the child's
#: own peak RSS and CPU seconds on its last line of stderr.
CHILD = """
import json, resource, sys
from agents.cli import main
code = main(sys.argv[1:])
use = resource.getrusage(resource.RUSAGE_SELF)
sys.stderr.write(json.dumps({"peak_rss_mb": use.ru_maxrss / 1024.0, "cpu_s": use.ru_utime + use.ru_stime}) + "\\n")
sys.exit(code)
"""

#: Measured on the shared 2-core machine (load about 6): 12 s of CPU, 37 s of wall time,
#: peak RSS 734 MB (positions, G_hat of every step: every = 1 while n * steps <= 2,000,000,
#: the 20 MB summary). The bounds leave room for another machine and a loaded CI.
CPU_LIMIT_S, WALL_LIMIT_S, RSS_LIMIT_MB = 180.0, 1800.0, 1500.0


@pytest.mark.slow
def test_a_100000_sensor_cycle_runs_20_steps_through_the_command_line(tmp_path):
    scenario, out = tmp_path / "cycle-100k.toml", tmp_path / "out"
    scenario.write_text(SCENARIO)
    cmd = [sys.executable, "-c", CHILD, "run", str(scenario), "--engine", "vectorized", "--out", str(out), "--quiet"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=WALL_LIMIT_S)
    assert done.returncode == 0, f"swarm run failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    usage = json.loads(done.stderr.strip().splitlines()[-1])
    with open(out / "summary.json") as fh:
        summary = json.load(fh)
    assert (summary["status"], summary["engine"], summary["n"], summary["steps"]) == ("completed", "vectorized",
                                                                                     100_000, 20)
    assert np.isfinite(summary["final"]["optimality_error"]) and summary["final"]["consensus_error"] > 0
    lines = (out / "timeseries.csv").read_text().strip().splitlines()
    assert len(lines) == 1 + 21 and lines[-1].startswith("20,")
    with np.load(out / "trajectory.npz") as saved:
        positions = saved["positions"]
    assert positions.shape[1:] == (100_000, 3) and np.isfinite(positions[-1]).all()
    assert usage["peak_rss_mb"] < RSS_LIMIT_MB, usage
    assert usage["cpu_s"] < CPU_LIMIT_S, usage
