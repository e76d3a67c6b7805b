"""Launcher of the bare Zenoh consensus loop: n fresh interpreters doing synchronous rounds.

Router layout: this process opens an embedded zenoh router (mode "router", listening on
tcp/127.0.0.1 with port 0 read back from the admin space, multicast scouting off) and every
agent is a client of it — the layout of the processes engine. Peer layout: no router; every
agent is a peer listening on its own port below 32768 and connecting to the neighbours of
higher id, so the links mirror the graph (gossip and multicast scouting off).

Usage::

    python benchmarks/bare_loop.py --n 10 --graph cycle --rounds 500 [--layout peer] [--json]
"""

import argparse
import json
import os
import selectors
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import uuid

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from procs import ChildGroup, free_ports, memory_of  # noqa: E402

__all__ = ["open_router", "graph_spec", "run_bare", "summarize"]

WORKER = os.path.join(HERE, "bare_worker.py")


def open_router(port=0):
    """Open an embedded zenoh router on 127.0.0.1; return ``(session, endpoint)``.

    With ``port=0`` the kernel picks the port, read back from the router's admin space; if
    that fails the router is reopened on a free port below 32768.
    """
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/delay", "0")  # no scouting to wait for: opens in ~25 ms, not 500
    conf.insert_json5("transport/shared_memory/enabled", "false")  # see bare_worker.make_config
    conf.insert_json5("adminspace/enabled", "true")
    session = zenoh.open(conf)
    if port:
        return session, f"tcp/127.0.0.1:{port}"
    for reply in session.get(f"@/{session.zid()}/router", timeout=5.0):
        if reply.ok is not None:
            locators = json.loads(reply.ok.payload.to_string()).get("locators", [])
            tcp = [loc for loc in locators if loc.startswith("tcp/127.0.0.1:")]
            if tcp:
                return session, tcp[0]
    session.close()
    return open_router(free_ports(1)[0])


def graph_spec(kind, n, *, seed=0, dim=3):
    """Return ``[{neighbours, degrees, x0}]`` per agent of the ``kind`` graph on n nodes.

    ``x0`` is the agent's x_i(0) (:func:`bare_worker.initial_state`), row-major, so that the
    worker needs no numpy.
    """
    from bare_worker import initial_state
    from consensus.network.graphs import build_graph

    graph = build_graph(kind, n, seed=seed)
    degrees = dict(graph.degree())
    specs = []
    for i in range(n):
        neighbours = sorted(int(j) for j in graph.neighbors(i))
        specs.append({"neighbours": neighbours,
                      "degrees": {str(j): degrees[j] for j in [i, *neighbours]},
                      "x0": initial_state(seed, i, dim).ravel().tolist()})
    return specs


def _worker_argv(i, spec, run_id, args, endpoint, ports):
    argv = [*args.get("prefix", ()), sys.executable, args["worker"], "--id", str(i), "--run-id", run_id, "--spec", json.dumps(spec),
            "--layout", args["layout"], "--rounds", str(args["rounds"]), "--dim", str(args["dim"]),
            "--seed", str(args["seed"]), "--timeout", str(args["timeout_s"]),
            "--startup-timeout", str(args["startup_timeout_s"]), "--t-spawn", repr(time.time())]
    if args["layout"] == "router":
        argv += ["--connect", endpoint]
    else:
        peers = [f"tcp/127.0.0.1:{ports[j]}" for j in spec["neighbours"] if j > i]
        argv += ["--port", str(ports[i]), "--peer-endpoints", json.dumps(peers)]
    if args["report_state"]:
        argv.append("--report-state")
    if args["lease_ms"]:
        argv += ["--lease-ms", str(args["lease_ms"])]
    return argv


def run_bare(n, graph="cycle", *, rounds=200, layout="router", dim=3, seed=0, timeout_s=10.0,
             startup_timeout_s=None, report_state=False, lease_ms=None, worker=WORKER,
             same_layout=True):
    """Run the bare loop once and return its aggregated report (see :func:`summarize`).

    ``worker`` is the agent script (default ``bare_worker.py``); another script that speaks
    the same protocol and command line can be compared with it in the same run. With
    ``same_layout`` (and ``setarch`` installed) every worker starts with address-space
    randomisation off, so all have the same memory layout: n processes taking turns on
    2 cores then cost 15-30 % less CPU per round here (benchmarks/README.md).

    Raises
    ------
    RuntimeError
        If an agent fails (its stderr tail is in the message) or the run overruns.
    """
    if layout not in ("router", "peer"):
        raise ValueError(f"layout: expected 'router' or 'peer', got {layout!r}")
    startup_timeout_s = startup_timeout_s or 30.0 + 0.6 * n
    args = dict(layout=layout, rounds=rounds, dim=dim, seed=seed, timeout_s=timeout_s,
                startup_timeout_s=startup_timeout_s, report_state=report_state, lease_ms=lease_ms,
                worker=worker, prefix=layout_prefix(same_layout))
    specs = graph_spec(graph, n, seed=seed, dim=dim)
    run_id = uuid.uuid4().hex[:12]
    router, endpoint = open_router() if layout == "router" else (None, None)
    ports = free_ports(n) if layout == "peer" else None
    try:
        with tempfile.TemporaryDirectory(prefix="bare-loop-") as tmp, ChildGroup() as group:
            t_launch, cpu_launch = time.time(), time.process_time()
            for i, spec in enumerate(specs):
                with open(os.path.join(tmp, f"{i}.err"), "w") as err:
                    group.start(_worker_argv(i, spec, run_id, args, endpoint, ports),
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, text=True)
            t_go = _start_barrier(group, t_launch + startup_timeout_s + 10.0, tmp)
            cpu_go = time.process_time()
            failed = group.wait_all(t_go + rounds * timeout_s + 30.0)
            cpu_rounds = time.process_time() - cpu_go
            if failed:
                raise RuntimeError(_failure(group, group.children.index(failed[0]), tmp))
            workers = [json.loads(p.stdout.read().strip().splitlines()[-1]) for p in group.children]
            router_memory = memory_of() if router is not None else None
            router_cpu_s = time.process_time() - cpu_launch
    finally:
        if router is not None:
            router.close()
    report = summarize(workers, n=n, graph=graph, layout=layout, t_launch=t_launch, t_go=t_go,
                       router_memory=router_memory)
    report["launcher_cpu_s"] = router_cpu_s
    report["same_layout"] = bool(layout_prefix(same_layout))
    # The launcher from the go to the last agent's exit: the router's share of the rounds.
    report["router_cpu_rounds_s"] = cpu_rounds
    agents_us = 1e6 * report["cpu_s_per_agent"] * n / rounds
    report["cpu_us_per_round"] = {"agent": agents_us, "launcher": 1e6 * cpu_rounds / rounds,
                                  "total": agents_us + 1e6 * cpu_rounds / rounds}
    return report


def layout_prefix(same_layout):
    """Return the command prefix that starts a worker without address-space randomisation."""
    setarch = shutil.which("setarch") if same_layout else None
    return [setarch, "-R"] if setarch else []


def _failure(group, i, tmp):
    proc = group.children[i]
    code = proc.poll()
    with open(os.path.join(tmp, f"{i}.err")) as fh:
        tail = fh.read().strip().splitlines()[-3:]
    return f"bare agent {i} {'running' if code is None else f'exited {code}'}: {' | '.join(tail)}"


def _start_barrier(group, deadline, tmp):
    """Wait for every agent's ``ready`` line, then send ``go`` to all; return when.

    Raises
    ------
    RuntimeError
        If an agent exits (or closes its stdout) first.
    TimeoutError
        If some agent is not ready by the wall-clock ``deadline``.
    """
    selector = selectors.DefaultSelector()
    for i, proc in enumerate(group.children):
        selector.register(proc.stdout, selectors.EVENT_READ, i)
    waiting = set(range(len(group.children)))
    while waiting:
        if time.time() > deadline:
            raise TimeoutError(f"agents {sorted(waiting)[:10]} not ready by the start-up timeout")
        for key, _ in selector.select(timeout=0.1):
            line = key.fileobj.readline()
            if line.strip() != "ready":
                raise RuntimeError(_failure(group, key.data, tmp))
            waiting.discard(key.data)
            selector.unregister(key.fileobj)
    selector.close()
    t_go = time.time()
    try:
        for proc in group.children:
            proc.stdin.write("go\n")
            proc.stdin.flush()
    except OSError as exc:
        raise RuntimeError(f"sending go: {exc}") from None
    return t_go


def summarize(workers, *, n, graph, layout, t_launch, t_go, router_memory=None):
    """Return the run's figures from the agents' reports.

    ``rounds_per_s`` is R over the span from the go (every agent ready; round 0 starts) to
    the last agent's end; ``startup_s`` (all-alive) is from the first launch to the last
    agent's ready;
    memory figures are means over the agents, in MB.
    """
    rounds = workers[0]["rounds"]
    span = max(w["t_end"] for w in workers) - t_go
    mean = lambda key: statistics.fmean(w[key] for w in workers if w[key] is not None)  # noqa: E731
    return {
        "n": n, "graph": graph, "layout": layout, "rounds": rounds,
        "rounds_per_s": rounds / span,
        "startup_s": max(w["t_ready"] for w in workers) - t_launch,
        "startup_median_s": statistics.median(w["startup_s"] for w in workers),
        "import_median_s": statistics.median(w["t_imported"] - w["t_spawn"] for w in workers),
        "rss_mb": mean("rss_mb"), "hwm_mb": mean("hwm_mb"),
        "private_mb": mean("private_mb"), "pss_mb": mean("pss_mb"),
        "cpu_s_per_agent": mean("cpu_s"),
        "router_rss_mb": router_memory["rss_mb"] if router_memory else None,
        "done_missing": sum(len(w["done_missing"]) for w in workers),
        "workers": workers,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run the bare Zenoh consensus loop once.")
    parser.add_argument("--n", type=int, default=10)
    parser.add_argument("--graph", default="cycle")
    parser.add_argument("--rounds", type=int, default=200)
    parser.add_argument("--layout", choices=("router", "peer"), default="router")
    parser.add_argument("--dim", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=10.0, help="longest wait for one message, s")
    parser.add_argument("--report-state", action="store_true", help="keep each agent's final x_i")
    parser.add_argument("--lease-ms", type=int, help="zenoh link lease of the agents (default: zenoh's)")
    parser.add_argument("--worker", default=WORKER, help="agent script (default: bare_worker.py)")
    parser.add_argument("--aslr", action="store_true",
                        help="keep address-space randomisation (default: off, one layout for all workers)")
    parser.add_argument("--json", action="store_true", help="print the whole report as JSON")
    args = parser.parse_args(argv)
    try:
        report = run_bare(args.n, args.graph, rounds=args.rounds, layout=args.layout, dim=args.dim,
                          seed=args.seed, timeout_s=args.timeout, report_state=args.report_state,
                          lease_ms=args.lease_ms, worker=args.worker, same_layout=not args.aslr)
    except (RuntimeError, TimeoutError, ValueError) as exc:
        print(f"bare_loop: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bare_loop: interrupted", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{report['layout']} {report['graph']} n={report['n']}: "
              f"{report['rounds_per_s']:.0f} rounds/s, all alive after {report['startup_s']:.2f} s, "
              f"RSS {report['rss_mb']:.1f} MB ({report['private_mb']:.1f} MB private) per agent")
    return 0


if __name__ == "__main__":
    sys.exit(main())
