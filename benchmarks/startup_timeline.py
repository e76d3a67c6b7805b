"""Where a run's start-up goes: the timeline and the CPU seconds of every process up to START.

Runs the benchmark scenario of :mod:`engine` (3D, a cycle of n, the default estimator
``"flow"``) on the processes engine with ``SWARM_STARTUP_TRACE`` set
(:mod:`agents.timeline`), and prints, per run, when the agents reach each step of the
start-up (median, 90th percentile and last agent, seconds from the launch) with the CPU
seconds they have used by then, the monitor's and the launcher's (whose process holds the
embedded router) steps, and the CPU seconds to START summed over every process.

Variants run interleaved (one run of each in turn), so that they share the machine's load;
each is a name and environment settings for the run (``PYTHONPATH=DIR`` runs another copy
of the code)::

    python benchmarks/startup_timeline.py --n 500 --runs 2 \\
        --variant base --variant 'one-rx:ZENOH_RUNTIME=(rx: (worker_threads: 1))'
"""

import argparse
import json
import os
import statistics
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from engine import run_engine  # noqa: E402

AGENT_STEPS = ("fork", "session", "subscribed", "hello", "heard", "handshake", "token", "start")
OTHER_STEPS = {"launcher": ("router", "requested", "start"), "fork-server": ("ready", "forked", "forked_last"),
               "monitor": ("session", "subscribed", "all_ready", "start")}


def read_traces(folder):
    """Return ``{process name: {event: (monotonic_s, cpu_s)}}`` from a trace folder."""
    traces = {}
    for name in os.listdir(folder):
        events = {}
        with open(os.path.join(folder, name)) as fh:
            for line in fh:
                fields = line.rstrip("\n").split("\t")
                if len(fields) != 3:  # "imported<TAB>modules": what a forked agent imported itself
                    events[fields[0]] = fields[1:]
                    continue
                event, t, cpu = fields
                events.setdefault(event, (float(t), float(cpu)))
                events[event + "_last"] = (float(t), float(cpu))
        traces[name[:-4]] = events
    return traces


def summarize(traces):
    """Return the figures of one run's traces (times from the launch, CPU seconds)."""
    t0 = traces["launcher"]["launch"][0]
    agents = [ev for name, ev in traces.items() if name.startswith("agent-")]
    steps = {}
    for step in AGENT_STEPS:
        times = sorted(ev[step][0] - t0 for ev in agents if step in ev)
        cpus = [ev[step][1] for ev in agents if step in ev]
        if times:
            steps[step] = {"median_s": statistics.median(times), "p90_s": times[int(0.9 * (len(times) - 1))],
                           "last_s": times[-1], "cpu_mean_s": statistics.fmean(cpus), "agents": len(times)}
    others = {who: {step: (traces[who][step][0] - t0, traces[who][step][1])
                    for step in wanted if step in traces.get(who, {})} for who, wanted in OTHER_STEPS.items()}
    cpu = {"agents": sum(ev["start"][1] for ev in agents if "start" in ev),
           "monitor": traces.get("monitor", {}).get("start", (0, 0))[1],
           "launcher+router": traces["launcher"].get("start", (0, 0))[1],
           "fork server": traces.get("fork-server", {}).get("forked_last", (0, 0))[1]}
    return {"agents": len(agents), "steps": steps, "others": others, "cpu": cpu, "cpu_total": sum(cpu.values())}


def one_run(n, steps, estimator, env, keep=None):
    """Run once with ``env`` added to the environment; return the figures (``error`` if it failed).

    ``keep``: a folder to leave the trace files in (default: a temporary one, removed).
    """
    saved = {k: os.environ.get(k) for k in (*env, "SWARM_STARTUP_TRACE")}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="startup-trace-") as tmp:
        folder = tmp if keep is None else keep
        os.makedirs(folder, exist_ok=True)
        os.environ.update(env, SWARM_STARTUP_TRACE=folder)
        try:
            fig = run_engine("cycle", n, steps=steps, estimator=estimator)
            row = {"completed": True, "startup_s": fig.get("monitor_startup_s"), "rss_mb": fig.get("rss_mb"),
                   "private_mb": fig.get("private_mb")}
        except RuntimeError as exc:
            row = {"completed": False, "error": str(exc)[:300]}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        row["load"] = load
        try:
            row.update(summarize(read_traces(folder)))
        except (KeyError, OSError, ValueError) as exc:
            row["trace_error"] = repr(exc)
    return row


def _variant(text):
    name, _, settings = text.partition(":")
    env = dict(item.split("=", 1) for item in settings.split(";") if item) if settings else {}
    return name, env


def print_run(name, row):
    print(f"\n### {name}: completed {row['completed']}, START at {row.get('startup_s') or float('nan'):.2f} s, "
          f"load {row['load']:.1f}, RSS {row.get('rss_mb') or float('nan'):.1f} MB/agent "
          f"({row.get('private_mb') or float('nan'):.1f} private) {row.get('error', '')}")
    if "steps" not in row:
        print(row.get("trace_error", ""))
        return
    print("\n| agent step | median s | p90 s | last s | mean CPU s/agent so far | agents |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for step, s in row["steps"].items():
        print(f"| {step} | {s['median_s']:.2f} | {s['p90_s']:.2f} | {s['last_s']:.2f} | {s['cpu_mean_s']:.4f} | "
              f"{s['agents']} |")
    print("\n| process: step | at s | CPU s so far |")
    print("| --- | ---: | ---: |")
    for who, steps in row["others"].items():
        for step, (t, cpu) in steps.items():
            print(f"| {who}: {step} | {t:.2f} | {cpu:.2f} |")
    cpu = row["cpu"]
    per = cpu["agents"] / max(row["agents"], 1)
    print(f"\nCPU s to START: agents {cpu['agents']:.1f} ({per * 1000:.1f} ms each), monitor {cpu['monitor']:.1f}, "
          f"launcher+router {cpu['launcher+router']:.1f}, fork server {cpu['fork server']:.1f}; "
          f"total {row['cpu_total']:.1f}", flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=500)
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--estimator", default="flow")
    parser.add_argument("--variant", action="append", type=_variant,
                        help="NAME[:KEY=VALUE;KEY=VALUE...] (default: one variant, 'base')")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--keep", metavar="DIR", help="keep each run's trace files in DIR/<variant>-<run>")
    args = parser.parse_args(argv)
    variants = args.variant or [("base", {})]
    rows = {name: [] for name, _ in variants}
    print(f"cycle of {args.n}, estimator {args.estimator}, load {os.getloadavg()}")
    for k in range(args.runs):
        for name, env in variants:
            keep = None if args.keep is None else os.path.join(args.keep, f"{name}-{k + 1}")
            row = one_run(args.n, args.steps, args.estimator, env, keep)
            rows[name].append(row)
            print_run(f"{name}, run {k + 1}", row)
    print("\n| variant | completed | START s (each run) | CPU s to START, all processes | "
          "agents' ms each | launcher+router CPU s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, got in rows.items():
        done = sum(r["completed"] for r in got)
        starts = ", ".join(f"{r.get('startup_s') or float('nan'):.1f}" for r in got)
        totals = ", ".join(f"{r.get('cpu_total', float('nan')):.1f}" for r in got)
        each = ", ".join(f"{1000 * r['cpu']['agents'] / max(r['agents'], 1):.0f}" for r in got if "cpu" in r)
        router = ", ".join(f"{r['cpu']['launcher+router']:.1f}" for r in got if "cpu" in r)
        print(f"| {name} | {done}/{len(got)} | {starts} | {totals} | {each} | {router} |")
    print(f"\nload average at the end {os.getloadavg()}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"n": args.n, "variants": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
