"""Benchmark of the real processes engine: ``swarm run`` on a generated scenario per (graph, n).

Each scenario is 3D, without constraint, with n sensors at seeded random positions around a
target at the origin, ``[network] graph = cycle | complete``, ``rounds_per_step = m`` and a
fixed number of steps. The run is ``swarm run SCENARIO --engine processes --out TMP --no-plots
--quiet`` in its own session; while it runs, the resident memory of its agent processes
(descendants whose command line names the agent) is sampled from /proc.

Usage::

    python benchmarks/engine.py --n 10 --graph cycle --steps 500 [--m 1] [--estimator flow] [--json]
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

from bare_loop import layout_prefix  # noqa: E402
from sampler import RunSampler, launched_at  # noqa: E402

__all__ = ["scenario_toml", "run_engine"]

SAMPLE_PERIOD_S = 0.25


def scenario_toml(graph, n, *, steps, rounds_per_step=1, seed=0, timeout_s=10.0, estimator="dac"):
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
# "dac": the paper's plain iteration, as measured in the tables of docs/benchmarks.md (the default is "flow").
estimator = "{estimator}"
"""


def _stop(proc, sampler):
    """Interrupt the run, give it time to clean up, then kill whatever of it is left.

    Only processes seen under the run and still the same (same start time) are killed.
    """
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    for pid in sorted(set(sampler.role) - {proc.pid}):
        if sampler.still_ours(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def run_engine(graph, n, *, steps, rounds_per_step=1, seed=0, engine="processes",
               timeout_s=10.0, run_timeout_s=None, swarm=None, same_layout=False, estimator="dac"):
    """Run ``swarm run`` once on the benchmark scenario; return its timing and memory figures.

    With ``same_layout`` the run is started under ``setarch -R``: the launcher and every
    process it starts (the personality is inherited) have address-space randomisation off,
    so all agents share one memory layout, as the bare loop's workers do by default.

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
            fh.write(scenario_toml(graph, n, steps=steps, rounds_per_step=rounds_per_step, estimator=estimator,
                                   seed=seed, timeout_s=timeout_s))
        out = os.path.join(tmp, "out")
        argv = [*layout_prefix(same_layout), swarm, "run", path, "--engine", engine, "--out", out,
                "--no-plots", "--quiet"]
        with open(os.path.join(tmp, "stderr"), "w+") as err:
            t0 = time.time()
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
            sampler = RunSampler(proc.pid)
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
        summary = _read_summary(out)
        if proc.returncode != 0:
            reason = (summary or {}).get("reason") or " | ".join(tail)
            raise RuntimeError(f"swarm run exited {proc.returncode}: {reason}")
        if summary is None:
            raise RuntimeError("swarm run wrote no summary.json")
    figures = _figures(summary, sampler, graph=graph, n=n, steps=steps, m=rounds_per_step,
                       engine=engine, wall=wall)
    figures["same_layout"] = bool(layout_prefix(same_layout))
    return figures


def _read_summary(out):
    try:
        with open(os.path.join(out, "summary.json")) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def _figures(summary, sampler, *, graph, n, steps, m, engine, wall):
    """Return the figures of one run from its summary.json and the /proc samples.

    ``startup_s`` is launch to start: the launcher's ``launch_to_end_s`` less the rounds
    (``wall_s``) and the baseline computed after them, so it also holds the few tenths of
    a second of shutdown and result hand-over; ``monitor_startup_s`` is summary.json's own
    ``timing.startup_s``: from the launch (the launcher's clock, ``--launched-at``) to START.
    ``cpu_us_per_round`` is the CPU time of each role during the rounds (START to the last
    step, located by ``--launched-at`` on the monitor's command line), per round.
    """
    timing = summary.get("timing", {})
    startup = timing.get("startup_s")
    if timing.get("launch_to_end_s") is not None and timing.get("wall_s") is not None:
        startup = timing["launch_to_end_s"] - timing["wall_s"] - (timing.get("baseline_wall_s") or 0.0)
    return {
        "n": n, "graph": graph, "engine": engine, "steps": steps, "rounds_per_step": m,
        "rounds": steps * m, "rounds_per_s": timing.get("rounds_per_s"),
        "wall_s": timing.get("wall_s"), "startup_s": startup,
        "monitor_startup_s": timing.get("startup_s"), "command_wall_s": wall,
        "timing": timing, **sampler.means(), "cpu_us_per_round": _round_cpu(timing, sampler),
        "optimality_error": summary.get("final", {}).get("optimality_error"),
        "consensus_error": summary.get("final", {}).get("consensus_error"),
    }


def _round_cpu(timing, sampler):
    """Return ``{role: CPU microseconds per round during the rounds}`` (None if not located)."""
    t0 = launched_at(sampler.monitor_cmdline())
    start, wall, rate = timing.get("startup_s"), timing.get("wall_s"), timing.get("rounds_per_s")
    if t0 is None or start is None or not wall or not rate:
        return None
    t_start = t0 + start
    rounds = rate * wall
    out = {role: 1e6 * sampler.cpu_s(role, t_start, t_start + wall) / rounds
           for role in ("agent", "monitor", "launcher")}
    out["total"] = sum(out.values())
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run the processes engine once on a benchmark scenario.")
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--graph", default="cycle")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--m", type=int, default=1, help="rounds_per_step")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--engine", default="processes", choices=("processes", "reference"))
    parser.add_argument("--estimator", default="dac", help="network.estimator (default: dac)")
    parser.add_argument("--print-scenario", action="store_true", help="print the TOML and exit")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.print_scenario:
        print(scenario_toml(args.graph, args.n, steps=args.steps, rounds_per_step=args.m, seed=args.seed,
                            estimator=args.estimator))
        return 0
    try:
        fig = run_engine(args.graph, args.n, steps=args.steps, rounds_per_step=args.m,
                         seed=args.seed, engine=args.engine, estimator=args.estimator)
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
