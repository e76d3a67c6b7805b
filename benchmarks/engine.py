"""Benchmark of the real processes engine: ``swarm run`` on a generated scenario per (graph, n).

Each scenario is 3D, without constraint, with n sensors at seeded random positions around a
target at the origin, ``[network] graph = cycle | complete``, ``rounds_per_step = m`` and a
fixed number of steps. The run is ``swarm run SCENARIO --engine processes --out TMP --no-plots
--quiet`` in its own session; while it runs, the resident memory of its agent processes
(descendants whose command line names the agent) is sampled from /proc.

Usage::

    python benchmarks/engine.py --n 10 --graph cycle --steps 500 [--m 1] [--json]
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from procs import memory_of  # noqa: E402

__all__ = ["scenario_toml", "run_engine"]

AGENT_MARKERS = ("agents.agent", "swarm agent")
SAMPLE_PERIOD_S = 0.25


def scenario_toml(graph, n, *, steps, rounds_per_step=1, seed=0, timeout_s=10.0):
    """Return the TOML text of the benchmark scenario of ``graph`` on ``n`` sensors.

    Sensors sit at seeded random directions from the target, 5 to 10 units away; the step
    ``h = 0.02 / n`` keeps every move small against that range, so no sensor nears the target.
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n,)))
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    positions = directions * rng.uniform(5.0, 10.0, size=(n, 1))
    rows = ",\n  ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in positions)
    return f"""name = "bench-{graph}-3d-n{n}"
description = "Benchmark: {n} sensors in 3D on a {graph} graph, {steps} steps, m = {rounds_per_step}"
dim = 3
seed = {seed}

[target]
position = [0.0, 0.0, 0.0]

[sensors]
positions = [
  {rows}
]

[control]
step = {0.02 / n!r}
steps = {steps}

[network]
graph = "{graph}"
rounds_per_step = {rounds_per_step}
timeout_s = {timeout_s!r}
"""


def _ppid(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return int(fh.read().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def descendants(root):
    """Return the pids of every live descendant of ``root``."""
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            ppid = _ppid(int(entry))
            if ppid is not None:
                parent[int(entry)] = ppid
    found = []
    for pid in parent:
        p = parent.get(pid)
        while p is not None and p > 1:
            if p == root:
                found.append(pid)
                break
            p = parent.get(p)
    return found


def _is_agent(pid):
    cmd = _cmdline(pid)
    return any(marker in cmd for marker in AGENT_MARKERS) and "monitor" not in cmd


class MemorySampler:
    """Peak VmRSS / private memory of each agent process seen under one root process."""

    def __init__(self, root):
        self.root = root
        self.peak = {}
        self.seen = set()

    def sample(self):
        for pid in descendants(self.root):
            self.seen.add(pid)
            if not _is_agent(pid):
                continue
            mem = memory_of(pid)
            if mem["rss_mb"] is None:
                continue
            old = self.peak.get(pid)
            if old is None or mem["rss_mb"] >= old["rss_mb"]:
                self.peak[pid] = mem

    def means(self):
        """Return the mean over agents of each peak figure (MB), and the agent count."""
        out = {"agents_sampled": len(self.peak)}
        for key in ("rss_mb", "private_mb", "pss_mb", "hwm_mb"):
            values = [m[key] for m in self.peak.values() if m[key] is not None]
            out[key] = float(np.mean(values)) if values else None
        return out


def _stop(proc, sampler):
    """Interrupt the run, give it time to clean up, then kill whatever is left."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    for pid in [proc.pid, *sorted(sampler.seen)]:
        for kill in (os.killpg, os.kill):
            try:
                kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
    proc.wait()


def run_engine(graph, n, *, steps, rounds_per_step=1, seed=0, engine="processes",
               timeout_s=10.0, run_timeout_s=None, swarm=None):
    """Run ``swarm run`` once on the benchmark scenario; return its timing and memory figures.

    Raises
    ------
    RuntimeError
        If the run exits non-zero (the tail of its stderr is in the message) or overruns.
    """
    swarm = swarm or shutil.which("swarm") or os.path.join(os.path.dirname(sys.executable), "swarm")
    run_timeout_s = run_timeout_s or 120.0 + 2.0 * n + steps * rounds_per_step * 0.5
    with tempfile.TemporaryDirectory(prefix="bench-engine-") as tmp:
        path = os.path.join(tmp, "scenario.toml")
        with open(path, "w") as fh:
            fh.write(scenario_toml(graph, n, steps=steps, rounds_per_step=rounds_per_step,
                                   seed=seed, timeout_s=timeout_s))
        out = os.path.join(tmp, "out")
        argv = [swarm, "run", path, "--engine", engine, "--out", out, "--no-plots", "--quiet"]
        with open(os.path.join(tmp, "stderr"), "w+") as err:
            t0 = time.time()
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
            sampler = MemorySampler(proc.pid)
            try:
                while proc.poll() is None:
                    if time.time() - t0 > run_timeout_s:
                        raise RuntimeError(f"swarm run overran {run_timeout_s:.0f} s")
                    sampler.sample()
                    time.sleep(SAMPLE_PERIOD_S)
            finally:
                _stop(proc, sampler)
            wall = time.time() - t0
            err.seek(0)
            tail = err.read().strip().splitlines()[-3:]
        if proc.returncode != 0:
            raise RuntimeError(f"swarm run exited {proc.returncode}: {' | '.join(tail)}")
        with open(os.path.join(out, "summary.json")) as fh:
            summary = json.load(fh)
    return _figures(summary, sampler, graph=graph, n=n, steps=steps, m=rounds_per_step,
                    engine=engine, wall=wall)


def _figures(summary, sampler, *, graph, n, steps, m, engine, wall):
    timing = summary.get("timing", {})
    return {
        "n": n, "graph": graph, "engine": engine, "steps": steps, "rounds_per_step": m,
        "rounds": steps * m, "rounds_per_s": timing.get("rounds_per_s"),
        "wall_s": timing.get("wall_s"), "startup_s": timing.get("startup_s"),
        "command_wall_s": wall, "timing": timing, **sampler.means(),
        "optimality_error": summary.get("final", {}).get("optimality_error"),
        "consensus_error": summary.get("final", {}).get("consensus_error"),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run the processes engine once on a benchmark scenario.")
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--graph", default="cycle")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--m", type=int, default=1, help="rounds_per_step")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--engine", default="processes", choices=("processes", "reference"))
    parser.add_argument("--print-scenario", action="store_true", help="print the TOML and exit")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.print_scenario:
        print(scenario_toml(args.graph, args.n, steps=args.steps, rounds_per_step=args.m, seed=args.seed))
        return 0
    try:
        fig = run_engine(args.graph, args.n, steps=args.steps, rounds_per_step=args.m,
                         seed=args.seed, engine=args.engine)
    except RuntimeError as exc:
        print(f"engine: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    if args.json:
        print(json.dumps(fig))
    else:
        print(json.dumps({k: v for k, v in fig.items() if k != "timing"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
