"""Where one agent's CPU goes, thread by thread: the processes engine against the bare loop.

Runs the bare Zenoh loop (``bare_loop.py``) and ``swarm run`` of the benchmark scenario
(``engine.py``) one after the other on the same graph, and while each runs reads, from
``/proc/<pid>/task/*/stat``, the CPU time of every thread of one agent and of the process that
holds the router (the launcher), over a window in the middle of the run. Each thread's CPU is
divided by the rounds of that window (the run's rounds/s times the window): microseconds per
round. The agent's main thread is where its Python runs (and zenoh's ``put`` and ``recv``);
``rx-*``, ``tx-*``, ``app-*``, ``net-*`` and ``acc-*`` are zenoh's runtime threads. Over the same
window it reads every process of the run too (all agents, the monitor, the process that holds
the router, anything else): the second table, where the two cores' time goes.

Usage::

    python benchmarks/agent_threads.py [--n 10] [--estimators dac,flow] [--window 8] [--agent 3]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from engine import scenario_toml  # noqa: E402
from procs import machine_info  # noqa: E402
from sampler import cmdline, descendants, proc_table  # noqa: E402

__all__ = ["ROLES", "process_cpu", "role_of", "run_cpu", "thread_cpu", "measure", "main"]

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
GROUPS = ("main", "rx", "tx", "app", "net", "acc", "other")
ROLES = ("agents", "monitor", "router process", "other")


def thread_cpu(pid):
    """Return ``{group: CPU seconds}`` of the threads of ``pid`` (user + system), by :data:`GROUPS`."""
    out = dict.fromkeys(GROUPS, 0.0)
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as fh:
                stat = fh.read()
        except OSError:  # the thread ended meanwhile
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2:].split()
        cpu = (int(fields[11]) + int(fields[12])) * TICK_S  # utime, stime
        group = "main" if tid == str(pid) else name.split("-")[0] if name.split("-")[0] in GROUPS else "other"
        out[group] += cpu
    return out


def process_cpu(pid):
    """Return the CPU seconds (user + system, every thread) of process ``pid``."""
    with open(f"/proc/{pid}/stat") as fh:
        stat = fh.read()
    fields = stat[stat.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) * TICK_S


def role_of(comm, cmd):
    """Return the :data:`ROLES` entry of a process of the run other than its root, from its name and command line."""
    if comm.startswith("agent ") or "bare_worker.py" in cmd:
        return "agents"
    return "monitor" if "agents.monitor" in cmd else "other"


def run_cpu(root):
    """Return ``{pid: (role, CPU seconds)}`` of ``root`` (the router's process) and every process under it."""
    out = {root: ("router process", process_cpu(root))}
    for pid in (p for p in descendants(proc_table(), root) if p != root):
        try:
            with open(f"/proc/{pid}/comm") as fh:
                comm = fh.read().strip()
            out[pid] = (role_of(comm, cmdline(pid)), process_cpu(pid))
        except OSError:  # it ended meanwhile
            continue
    return out


def _find(root, match, deadline):
    """Return the pid of the first process under ``root`` whose ``(comm, cmdline)`` satisfies ``match``, waiting for it."""
    while time.monotonic() < deadline:
        for pid in descendants(proc_table(), root):
            try:
                with open(f"/proc/{pid}/comm") as fh:
                    comm = fh.read().strip()
            except OSError:
                continue
            if match(comm, cmdline(pid)):
                return pid
        time.sleep(0.05)
    raise RuntimeError("the process to sample did not appear")


def _window(agent, router, warmup_s, window_s):
    time.sleep(warmup_s)
    try:
        a0, r0, p0 = thread_cpu(agent), thread_cpu(router), run_cpu(router)
        time.sleep(window_s)
        a1, r1, p1 = thread_cpu(agent), thread_cpu(router), run_cpu(router)
    except FileNotFoundError:
        raise RuntimeError("the run ended before the window did: give it more --rounds") from None
    roles = dict.fromkeys(ROLES, 0.0)
    for pid, (role, cpu) in p1.items():
        if pid in p0:  # a process of the whole window
            roles[role] += cpu - p0[pid][1]
    return ({g: a1[g] - a0[g] for g in GROUPS}, {g: r1[g] - r0[g] for g in GROUPS}, roles)


def measure(kind, n, agent, *, rounds, warmup_s, window_s):
    """Run ``kind`` ("bare", or an estimator of the engine) once; return its rate and per-round CPU."""
    with tempfile.TemporaryDirectory() as tmp:
        if kind == "bare":
            argv = [sys.executable, os.path.join(HERE, "bare_loop.py"), "--n", str(n), "--rounds", str(rounds),
                    "--layout", "router", "--json"]
            out, match = subprocess.PIPE, lambda comm, cmd: f"bare_worker.py --id {agent} " in cmd
        else:
            path = os.path.join(tmp, "scenario.toml")
            with open(path, "w") as fh:
                fh.write(scenario_toml("cycle", n, steps=rounds, estimator=kind))
            swarm = os.path.join(os.path.dirname(sys.executable), "swarm")
            argv = [swarm, "run", path, "--engine", "processes", "--out", os.path.join(tmp, "out"), "--no-plots"]
            out, match = subprocess.DEVNULL, lambda comm, cmd: comm == f"agent {agent}"
        # the launcher holds the router in both: the bare loop's and swarm run's
        proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.DEVNULL, text=True)
        pid = _find(proc.pid, match, time.monotonic() + 60)
        agent_cpu, router_cpu, roles = _window(pid, proc.pid, warmup_s, window_s)
        stdout, _ = proc.communicate(timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"{kind}: exited {proc.returncode}")
        if kind == "bare":
            rate = json.loads(stdout.strip().splitlines()[-1])["rounds_per_s"]
        else:
            with open(os.path.join(tmp, "out", "summary.json")) as fh:
                rate = json.load(fh)["timing"]["rounds_per_s"]
    per_round = 1e6 / (rate * window_s)
    return {"kind": kind, "rounds_per_s": rate,
            "agent_us": {g: v * per_round for g, v in agent_cpu.items()},
            "router_us": sum(router_cpu.values()) * per_round,
            "run_us": {r: v * per_round for r, v in roles.items()}, "run_cores": sum(roles.values()) / window_s}


def _markdown(head, cells):
    """Return a Markdown table: the header ``head``, then one line per list of ``cells`` (first column left)."""
    lines = ["| " + " | ".join(head) + " |", "| --- |" + " ---: |" * (len(head) - 1)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in cells])


def table(rows):
    """Return the Markdown table of :func:`measure`'s rows."""
    head = ["run", "rounds/s", *[f"agent {g}" for g in GROUPS], "agent total", "router (all agents)"]
    return _markdown(head, ([row["kind"], f"{row['rounds_per_s']:.0f}", *[f"{row['agent_us'][g]:.1f}" for g in GROUPS],
                             f"{sum(row['agent_us'].values()):.1f}", f"{row['router_us']:.1f}"] for row in rows))


def run_table(rows):
    """Return the Markdown table of where the whole run's CPU goes, µs per round, from :func:`measure`'s rows."""
    head = ["run", "rounds/s", *ROLES, "all", "cores busy"]
    return _markdown(head, ([row["kind"], f"{row['rounds_per_s']:.0f}", *[f"{row['run_us'][r]:.0f}" for r in ROLES],
                             f"{sum(row['run_us'].values()):.0f}", f"{row['run_cores']:.2f}"] for row in rows))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--estimators", default="dac,flow", help="engine runs beside the bare loop")
    parser.add_argument("--agent", type=int, default=3, help="the agent whose threads are read")
    parser.add_argument("--rounds", type=int, default=24000,
                        help="rounds (steps, m = 1) of each run: enough to outlast the warm-up and the window")
    parser.add_argument("--no-bare", action="store_true", help="the engine runs only")
    parser.add_argument("--warmup", type=float, default=4.0, help="s from the agent's start to the window")
    parser.add_argument("--window", type=float, default=8.0, help="s of the window")
    args = parser.parse_args(argv)
    rows = [measure(kind, args.n, args.agent, rounds=args.rounds, warmup_s=args.warmup, window_s=args.window)
            for kind in ["bare"] * (not args.no_bare) + [e for e in args.estimators.split(",") if e]]
    info = machine_info()
    print(f"{info.get('cpu')}, {info.get('nproc')} cores, load {os.getloadavg()[0]:.1f}; cycle of {args.n}, "
          f"3D, m = 1; agent {args.agent}'s threads over {args.window:g} s, µs per round\n")
    print(table(rows))
    print("\nevery process of each run over the same window, µs per round:\n")
    print(run_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
