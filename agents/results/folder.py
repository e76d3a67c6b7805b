"""The results folder of a run (docs/results.md), written the same way for every engine.

``write_results(result, out)`` writes::

    scenario.toml     the resolved scenario as run (load it to run it again)
    summary.json      the numbers of the run, its baseline, network and timing
    timeseries.csv    one row per step
    trajectory.npz    positions (and G_hat) at every step, swarm and baseline; the final
                      angles at the target (angles_deg, baseline_angles_deg) up to
                      1,000 sensors; the edges when summary.json does not list them
    status.json       how the run ended (while it runs, the monitor keeps it at "running")
    logs/             each process's stderr (agent-<i>.log, monitor.log), failed runs only
    trajectories.png  sensor paths around the target
    optimality_error.png

Every file is written to a temporary name and renamed into place, ``summary.json``
last, so a reader never sees half a file and a folder with a summary is complete.
A failed or interrupted run (few or no steps) still gives a readable folder.
"""

import csv
import io
import json
import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np

from agents.results.atomic import write_atomic
from agents.results.angles import full_angles
from agents.results.live import write_status
from agents.results.previous import previous_files, remove_stale
from agents.results.summary import build_summary, consensus_errors, sorted_edges, timeseries_rows
from agents.results.tracking import write_tracking_files
from scenarios.loader import dump_toml

__all__ = ["PATHS_MAX_N", "default_out_dir", "write_folder", "write_results"]

#: Above this many sensors trajectories.png is not drawn (``plots_skipped`` in summary.json).
PATHS_MAX_N = 200


def default_out_dir(scenario, *, root="runs"):
    """Create and return a new folder ``runs/<name>-<UTC YYYYmmdd-HHMMSS>`` (made unique).

    A second run in the same second gets ``-2``, ``-3``, ... appended.
    """
    name = re.sub(r"[^A-Za-z0-9._-]+", "-", scenario.name).strip("-.") or "run"
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    Path(root).mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        path = Path(root) / (f"{name}-{stamp}" if k == 1 else f"{name}-{stamp}-{k}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{root}: no free folder name for {name}-{stamp}")



def write_results(result, out, plots=True):
    """Write the results folder of a run and return its path.

    Parameters
    ----------
    result : agents.results.runresult.RunResult
        From any engine; ``swarm`` and ``baseline`` may be short (or None) when the run
        failed or was interrupted.
    out : str or Path
        The folder (created if missing; files in it are replaced, and the files of a
        previous result there that this run does not write are removed).
    plots : bool
        Whether to draw the PNG plots.

    Returns
    -------
    Path
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    old_files = previous_files(out)
    consensus = consensus_errors(result.swarm, result.scenario.law())
    summary = build_summary(result, consensus=consensus)
    write_atomic(out / "scenario.toml", dump_toml(result.scenario.resolved))
    write_atomic(out / "timeseries.csv", _csv_text(*timeseries_rows(result, consensus=consensus)))
    write_atomic(out / "trajectory.npz", _npz_bytes(result, summary))
    summary["files"] = ["scenario.toml", "summary.json", "timeseries.csv", "trajectory.npz", "status.json"]
    if plots:
        summary["files"] += _write_plots(result, out, consensus, summary)
    summary["files"] += write_tracking_files(result, out, plots=plots)
    summary["files"] += _write_logs(result, out)
    write_status(out, result.status, summary["steps"] if result.swarm is not None else -1, reason=result.reason)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    remove_stale(out, old_files, summary["files"])
    return out


def write_folder(result, out, *, plots):
    """Write the results folder (:func:`write_results`); return its summary as ``summary.json`` holds it.

    Ctrl-C or SIGTERM meanwhile still leaves a folder: the write starts again without
    plots, signals ignored, and the run is then "interrupted".
    """
    try:
        write_results(result, out, plots=plots)
    except KeyboardInterrupt:
        previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            result.status = "interrupted"
            result.reason = "interrupted while the results were written" + (
                f" (the run: {result.reason})" if result.reason else "")
            write_results(result, out, plots=False)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    with open(os.path.join(out, "summary.json")) as fh:
        return json.load(fh)


def _write_logs(result, out):
    """Write ``logs/<name>`` for each of the run's logs; return their paths in the folder."""
    logs = getattr(result, "logs", None) or {}
    if not logs:
        return []
    (out / "logs").mkdir(exist_ok=True)
    for name, text in logs.items():
        write_atomic(out / "logs" / name, text)
    return [f"logs/{name}" for name in sorted(logs)]


def _csv_text(header, rows):
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)  # None as an empty cell, a float as its repr (str of a float is its repr)
    return buf.getvalue()


def _npz_bytes(result, summary):
    sc = result.scenario
    arrays = {"target": sc.target}
    for label, history in (("", result.swarm), ("baseline_", result.baseline)):
        if history is not None:
            arrays[f"{label}positions"] = np.asarray(history.positions, dtype=float)
            arrays[f"{label}optimality_error"] = np.asarray(history.optimality_error, dtype=float)
            if getattr(history, "stored_steps", None) is not None:  # [output] every: which rows are kept
                arrays[f"{label}stored_steps"] = np.asarray(history.stored_steps, dtype=int)
            angles = full_angles(history.positions[-1], sc.target) if len(history.positions) else None
            if angles is not None:
                arrays[f"{label}angles_deg"] = angles
    if summary.get("network") is not None and summary["network"]["edges"] is None:
        arrays["edges"] = sorted_edges(sc.graph())
    links = getattr(result.swarm, "links", None)
    if links is not None:  # a range run: the up intervals of its links
        arrays["edge_pairs"], arrays["edge_steps"] = links.pairs, links.steps
    if result.swarm is not None and result.swarm.G_hat is not None:
        arrays["G_hat"] = np.asarray(result.swarm.G_hat, dtype=float)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _write_plots(result, out, consensus, summary):
    """Draw both plots; a plot that cannot be drawn is reported, never fatal to the folder."""
    from agents.results.plots import plot_errors, plot_trajectories

    written = []
    plots = [("trajectories.png", lambda p: plot_trajectories(result, p)),
             ("optimality_error.png", lambda p: plot_errors(result, p, consensus))]
    if result.scenario.n > PATHS_MAX_N:  # matplotlib took 260 s for the 2,000 paths of n = 2,000
        summary["plots_skipped"] = {"trajectories.png": f"{result.scenario.n} sensors are more paths than "
                                    f"{PATHS_MAX_N}: the positions are in trajectory.npz"}
        plots = plots[1:]
    for name, draw in plots:
        tmp = out / f".{name}.{os.getpid()}.tmp.png"
        try:
            draw(tmp)
            os.replace(tmp, out / name)
            written.append(name)
        except Exception as exc:  # a broken plot must not lose the numbers of the run
            tmp.unlink(missing_ok=True)
            summary.setdefault("plot_errors", {})[name] = f"{type(exc).__name__}: {exc}"
            print(f"swarm: warning: {name} not drawn ({type(exc).__name__}: {exc})", file=sys.stderr)
    return written
