"""Does ``swarm sweep`` use every core? A sweep of 30 runs, its wall time against the runs' summed wall time.

    python benchmarks/sweep.py [--jobs 2] [--scenario swarm-uav-ugv-ring-3d] [--steps 600] [--out DIR]

The sweep varies ``network.graph`` (cycle, path, star, complete, grid) and ``seed`` (0..5) on the
reference engine. It prints the sweep's wall time, the sum of the runs' own ``wall_s`` (from
``sweep.csv``), the wall time of the same sweep on one worker (``--jobs 1``: the runs one after
another, with their loading and writing), both ratios, and the machine and its load: with two
cores busy the sweep takes a little over half the serial time.
"""

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from procs import machine_info  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--scenario", default="swarm-uav-ugv-ring-3d")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--out")
    args = parser.parse_args(argv)
    swarm = shutil.which("swarm") or os.path.join(os.path.dirname(sys.executable), "swarm")
    out = args.out or tempfile.mkdtemp(prefix="sweep-bench-")
    shutil.rmtree(out, ignore_errors=True)
    vary = ["--vary", "network.graph=cycle,path,star,complete,grid", "--vary", "seed=0,1,2,3,4,5"]
    common = [args.scenario, *vary, "--set", f"control.steps={args.steps}", "--engine", "reference", "--quiet"]
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    subprocess.run([swarm, "sweep", *common, "--out", out, "--jobs", str(args.jobs)], check=True)
    wall = time.perf_counter() - t0
    with open(os.path.join(out, "sweep.csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    runs = sum(float(r["wall_s"]) for r in rows if r["wall_s"])
    t1 = time.perf_counter()
    subprocess.run([swarm, "sweep", *common, "--out", out + "-serial", "--jobs", "1"], check=True)
    serial = time.perf_counter() - t1
    print("| runs | jobs | sweep wall s | summed run wall_s | sweep / summed | serial sweep (--jobs 1) s "
          "| sweep / serial |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    print(f"| {len(rows)} | {args.jobs} | {wall:.1f} | {runs:.1f} | {wall / runs:.2f} | {serial:.1f} "
          f"| {wall / serial:.2f} |")
    print("machine:", {**machine_info(), "load_before": load0, "load_after": os.getloadavg()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
