"""benchmarks/startup_timeline.py: a real run of a few agents with the start-up timeline on."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
N = 6


@pytest.mark.slow
def test_the_timeline_of_a_small_run_lines_up_with_its_summary(tmp_path):
    out = tmp_path / "timeline.json"
    argv = [sys.executable, str(BENCHMARKS / "startup_timeline.py"), "--n", str(N), "--steps", "3",
            "--json", str(out), "--keep", str(tmp_path / "traces")]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (row,) = json.loads(out.read_text())["variants"]["base"]
    assert row["completed"], row
    assert row["agents"] == N and all(s["agents"] == N for s in row["steps"].values()), row["steps"]
    medians = [row["steps"][s]["median_s"] for s in ("fork", "session", "subscribed", "handshake", "start")]
    assert medians == sorted(medians) and medians[0] > 0, medians
    # summary.json's timing.startup_s (the monitor's clock against --launched-at) is the
    # monitor's START line of the timeline, less the launcher's launch line.
    assert row["others"]["monitor"]["start"][0] == pytest.approx(row["startup_s"], abs=1e-3)
    cpu = row["cpu"]
    assert cpu["agents"] > 0 and cpu["monitor"] > 0 and cpu["launcher+router"] > 0
    assert row["cpu_total"] == pytest.approx(sum(cpu.values()))
    assert len(list((tmp_path / "traces" / "base-1").glob("agent-*.tsv"))) == N
    assert "| fork |" in proc.stdout and "CPU s to START" in proc.stdout
