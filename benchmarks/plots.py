"""Time ``swarm animate`` and the PNG plots of a run, and print a table.

(a) ``swarm animate`` of the shipped 12-sensor 3D run ``swarm-grid-3d-n12`` (500 steps,
drawn as 240 frames), as a subprocess from its results folder; (b) the two PNG plots of a
run of 200 sensors (``benchmarks/faster_study.toml`` with ``sensors.n = 200``), each plot
function timed on its own in this process. Both runs are made with the vectorized engine.

Usage::

    python benchmarks/plots.py [--repeat R] [--n N] [--work DIR]

The same script runs on an older checkout (it calls only ``agents.run``, the plot
functions and the ``swarm`` command next to this Python).
"""

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SWARM = Path(sys.executable).with_name("swarm")


def _best(fn, repeat):
    """Return the least wall time (s) of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def time_animate(work, repeat):
    """Return the seconds of ``swarm animate`` (240 frames of 12 sensors in 3D)."""
    run_dir = work / "grid12"
    subprocess.run([str(SWARM), "run", "swarm-grid-3d-n12", "--engine", "vectorized", "--no-plots",
                    "--quiet", "--force", "--out", str(run_dir)], check=True, stdout=subprocess.DEVNULL)
    gif = work / "grid12.gif"
    cmd = [str(SWARM), "animate", str(run_dir), "--out", str(gif), "--frames", "240"]
    return _best(lambda: subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL), repeat)


def time_plots(work, repeat, n):
    """Return ``{plot name: seconds}`` of the plots of a run of ``n`` sensors."""
    import agents
    from agents.results.plots import plot_errors, plot_trajectories

    run = agents.run(str(HERE / "faster_study.toml"), engine="vectorized",
                     set={"sensors.n": n, "control.k_I": 1.0, "control.step": 0.02, "control.steps": 600})
    result, consensus = run.result, run.consensus_error
    return {"trajectories.png": _best(lambda: plot_trajectories(result, work / "t.png"), repeat),
            "optimality_error.png": _best(lambda: plot_errors(result, work / "e.png", consensus), repeat)}


def main(argv=None):
    """Run both benchmarks and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="timings per case; the least is shown")
    ap.add_argument("--n", type=int, default=200, help="sensors of the plotted run (default 200)")
    ap.add_argument("--work", help="a folder for the runs (default: a temporary one, removed)")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="plots-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        rows = [("swarm animate, 12 sensors 3D, 240 frames", time_animate(work, args.repeat))]
        plots = time_plots(work, args.repeat, args.n)
        rows += [(f"{name}, {args.n} sensors", s) for name, s in plots.items()]
        rows.append((f"both plots, {args.n} sensors", sum(plots.values())))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    width = max(len(r[0]) for r in rows)
    print(f"{'case'.ljust(width)}  seconds")
    for name, s in rows:
        print(f"{name.ljust(width)}  {s:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
