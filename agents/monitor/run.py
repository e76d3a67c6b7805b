"""The monitor process of a run: start it, collect it, build and write its result.

Usage (normally started by the launcher)::

    python -m agents.monitor SCENARIO --run-id R --connect ENDPOINT [--out DIR]
"""

import pickle
import resource
import sys
import time

import zenoh

from agents import timeline
from agents.engines.progress import ProgressBar, follow_progress
from agents.monitor.monitor import Monitor, RunFailed
from agents.plan import check_supported, plan_run
from agents.results.folder import default_out_dir, write_results
from agents.results.console import print_summary
from agents.results.live import LiveFolder
from agents.results.runresult import RunResult
from agents.transport import wire
from agents.transport.errors import WaitTimeout, zenoh_message
from agents.transport.zconfig import client_config
from consensus.problem.divergence import cut_at_divergence
from consensus.problem.law import run_all_to_all

__all__ = ["final_status", "main", "monitor_run", "run_monitor"]


def monitor_run(session, scenario, keys, *, t0=None, recover=False, live_out=None, launcher_pid=None,
                snapshots=False):
    """Run the monitor's part of a run; return the :class:`RunResult` (any status).

    ``recover``: this monitor replaces one that died (:mod:`agents.monitor.recovery`);
    ``live_out``: the results folder to keep up to date as steps complete
    (:mod:`agents.results.live`); ``launcher_pid``: the launcher that started it, whose
    death interrupts the run; ``snapshots``: publish the snapshots the live Foxglove server
    follows (:mod:`agents.monitor.snapshot`).
    """
    t0 = time.monotonic() if t0 is None else t0
    plan = plan_run(scenario)
    deadline = time.monotonic() + plan.startup_s
    monitor = Monitor(session, scenario, plan, keys, recover=recover, launcher_pid=launcher_pid,
                      snapshots=snapshots)
    if live_out is not None and not plan.tracking:
        monitor.live = LiveFolder(live_out, scenario, monitor.collector)
    status, reason, t_start, t_end = "completed", "", None, None
    try:
        timeline.mark("subscribed")
        monitor.wait_ready(deadline)
        timeline.mark("all_ready")
        t_start = monitor.start(deadline)
        timeline.mark("start", t_start)
        timeline.write("monitor")
        monitor.collect()
        t_end = time.monotonic()
        monitor.end()
    except (WaitTimeout, RunFailed) as exc:
        status, reason = "failed", str(exc)
        monitor.abort()
    except KeyboardInterrupt:
        status, reason = "interrupted", "the launcher died" if monitor.launcher_gone else "interrupted by the user"
        monitor.abort()
    finally:
        if monitor.snapshots is not None:
            monitor.snapshots.update(force=True)
        cpu_s = _cpu_s()
        monitor.close()
        if monitor.live is not None:
            monitor.live.update(force=True)
            monitor.live.close()
    t_end = t_end or time.monotonic()
    result = _result(scenario, monitor, status, reason, t0, t_start, t_end)
    result.timing["monitor_cpu_s"] = cpu_s
    if monitor.snapshots is not None:
        result.timing["snapshot_cpu_s"] = monitor.snapshots.cpu_s
    return result


def _cpu_s():
    """Return the CPU seconds of this process so far (every thread)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def final_status(scenario, collector, status="completed", reason=""):
    """Return ``(swarm, baseline, status, reason)`` of a run whose collection ended with ``status``.

    A swarm or a baseline that diverged makes a completed run ``failed``; the live view
    calls this at the monitor's END to show the status the monitor writes.
    """
    law, ctl = scenario.law(), scenario["control"]
    gains = (law.k_I, law.k_E)
    swarm, diverged = cut_at_divergence(collector.history(), scenario.c, scenario.dim, ctl["step"], gains=gains)
    if diverged:
        status, reason = "failed", diverged
    # A run that did not complete is compared over the steps it did.
    steps = collector.steps if status == "completed" else swarm.steps
    baseline, base_diverged = cut_at_divergence(run_all_to_all(law, scenario.positions, steps,
                                                               tolerance=ctl["tolerance"]),
                                                scenario.c, scenario.dim, ctl["step"], "the baseline ", gains)
    if base_diverged and status == "completed":
        status, reason = "failed", base_diverged
    return swarm, baseline, status, reason


def _result(scenario, monitor, status, reason, t0, t_start, t_end):
    collector = monitor.collector
    t_base = time.monotonic()
    swarm, baseline, status, reason = final_status(scenario, collector, status, reason)
    wall = (t_end - t_start) if t_start is not None else 0.0
    rounds = collector.complete_steps * (1 if scenario.all_to_all else scenario["network"]["rounds_per_step"])
    timing = {"wall_s": wall, "rounds_per_s": rounds / wall if rounds and wall > 0 else None,
              "startup_s": (t_start - t0) if t_start is not None else None,
              "baseline_wall_s": time.monotonic() - t_base}
    dropped = dict(monitor.drops)
    for reason_name, count in collector.agent_drops().items():
        dropped[reason_name] += count
    extra = {"messages": {"dropped": dropped, "dropped_total": int(sum(dropped.values()))},
             "transport": {"layout": "client-router", "run_id": monitor.keys.root.split("/", 1)[1]}}
    if monitor.faults.tolerant:
        survivors = [i for i in range(scenario.n) if i not in monitor.faults.departed]
        extra["faults"] = monitor.faults.block(survivors, dropped)
    result = RunResult(scenario, "processes", swarm, baseline, status, reason, timing, extra)
    # A tracking run: swarm and baseline are replaced by the tracking runs (agents.monitor.tracking).
    if monitor.plan.consensus_fusion:
        from agents.monitor.consensus_tracking import consensus_tracking_result

        return consensus_tracking_result(result, collector)
    return result if monitor.fusion is None else monitor.fusion.finish(result, collector)


def run_monitor(scenario, run_id, connect, *, out=None, plots=True, result_file=None, t0=None,
                zenoh_config=None, recover=False, launcher_pid=None, quiet=True, snapshots=False):
    """Run the monitor of ``run_id``; write the results folder (or a result file); return the exit code.

    ``quiet=False`` (``swarm monitor`` on a terminal) draws the progress line ``swarm run`` draws.
    """
    t0 = time.monotonic() if t0 is None else t0
    check_supported(scenario)
    plan = plan_run(scenario)
    keys = wire.Keys(run_id)
    try:
        session = zenoh.open(client_config(connect, timeout_s=plan.startup_s,
                                           zenoh_config=zenoh_config, lease_ms=plan.lease_ms))
    except zenoh.ZError as exc:
        print(f"swarm monitor: cannot connect to {connect}: {zenoh_message(exc)}", file=sys.stderr)
        return 1
    timeline.mark("session")
    if out is None and result_file is None:
        out = default_out_dir(scenario)
    bar = ProgressBar(plan.steps, enabled=not quiet and sys.stderr.isatty())
    with session:
        progress = follow_progress(session, keys, bar) if bar.enabled else None
        try:
            result = monitor_run(session, scenario, keys, t0=t0, recover=recover, live_out=out,
                                 launcher_pid=launcher_pid, snapshots=snapshots)
        finally:
            if progress is not None:
                progress.undeclare()
            bar.close()
    orphaned = result.reason == "the launcher died" and out is not None
    if result_file is not None and not orphaned:
        with open(result_file, "wb") as fh:
            pickle.dump(result, fh)
    elif result_file is not None:  # nobody is left to write the folder
        write_results(result, out, plots=False)
    else:
        out = out or default_out_dir(scenario)
        write_results(result, out, plots=plots)
        print_summary(result, out)
    return {"completed": 0, "interrupted": 130}.get(result.status, 1)


def main(argv=None):
    """Entry point of ``python -m agents.monitor``: ``swarm monitor`` flags plus ``--result-file``."""
    import argparse

    from scenarios import load_scenario

    parser = argparse.ArgumentParser(prog="python -m agents.monitor")
    parser.add_argument("scenario")
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--connect", required=True)
    parser.add_argument("--out")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--result-file", help="write the pickled RunResult here instead of a folder")
    parser.add_argument("--launched-at", type=float,
                        help="time.monotonic() of the launch, so that startup_s counts from there")
    parser.add_argument("--zenoh-config")
    parser.add_argument("--launcher-pid", type=int, help="the launcher: its death interrupts the run")
    parser.add_argument("--recover", action="store_true",
                        help="replace a monitor that died: recover the steps it missed")
    parser.add_argument("--snapshots", action="store_true",
                        help="publish the snapshots the live Foxglove server follows (swarm run --foxglove)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    return run_monitor(load_scenario(args.scenario), args.run_id, args.connect, out=args.out,
                       plots=not args.no_plots, result_file=args.result_file, zenoh_config=args.zenoh_config,
                       t0=args.launched_at, recover=args.recover, launcher_pid=args.launcher_pid,
                       snapshots=args.snapshots)
