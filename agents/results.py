"""The results folder of a run (DESIGN.md section 5), written the same way for every engine.

``write_results(result, out)`` writes::

    scenario.toml     the resolved scenario as run (load it to run it again)
    summary.json      the numbers of the run, its baseline, network and timing
    timeseries.csv    one row per step
    trajectory.npz    positions (and G_hat) at every step, swarm and baseline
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
import sys
import time
from pathlib import Path

import numpy as np

from agents.summary import build_summary, consensus_errors, timeseries_rows
from agents.tracking_results import write_tracking_files
from scenarios.loader import dump_toml

__all__ = ["default_out_dir", "format_summary", "print_summary", "write_results"]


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


def _write_atomic(path, data):
    """Write bytes or text to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    os.replace(tmp, path)


def write_results(result, out, plots=True):
    """Write the results folder of a run and return its path.

    Parameters
    ----------
    result : agents.runresult.RunResult
        From any engine; ``swarm`` and ``baseline`` may be short (or None) when the run
        failed or was interrupted.
    out : str or Path
        The folder (created if missing; files in it are replaced).
    plots : bool
        Whether to draw the PNG plots.

    Returns
    -------
    Path
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    consensus = consensus_errors(result.swarm, result.scenario.law())
    summary = build_summary(result, consensus=consensus)
    _write_atomic(out / "scenario.toml", dump_toml(result.scenario.resolved))
    _write_atomic(out / "timeseries.csv", _csv_text(*timeseries_rows(result, consensus=consensus)))
    _write_atomic(out / "trajectory.npz", _npz_bytes(result))
    summary["files"] = ["scenario.toml", "summary.json", "timeseries.csv", "trajectory.npz"]
    if plots:
        summary["files"] += _write_plots(result, out, consensus, summary)
    summary["files"] += write_tracking_files(result, out, plots=plots)
    _write_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return out


def _csv_text(header, rows):
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow("" if v is None else repr(v) for v in row)
    return buf.getvalue()


def _npz_bytes(result):
    arrays = {"target": result.scenario.target}
    for label, history in (("", result.swarm), ("baseline_", result.baseline)):
        if history is not None:
            arrays[f"{label}positions"] = np.asarray(history.positions, dtype=float)
            arrays[f"{label}optimality_error"] = np.asarray(history.optimality_error, dtype=float)
    if result.swarm is not None and result.swarm.G_hat is not None:
        arrays["G_hat"] = np.asarray(result.swarm.G_hat, dtype=float)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _write_plots(result, out, consensus, summary):
    """Draw both plots; a plot that cannot be drawn is reported, never fatal to the folder."""
    from agents.plots import plot_errors, plot_trajectories

    written = []
    for name, draw in (("trajectories.png", lambda p: plot_trajectories(result, p)),
                       ("optimality_error.png", lambda p: plot_errors(result, p, consensus))):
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


#: Beyond this many sensor pairs the summary gives the range of the angles only.
MAX_ANGLES_SHOWN = 10


def _fmt(value, spec=".3g"):
    return "n/a" if value is None else format(value, spec)


def print_summary(result, out, file=None):
    """Print a short human summary of a run and where its results are."""
    print(format_summary(build_summary(result), out), file=file or sys.stdout)


def format_summary(s, out):
    """Return the lines of :func:`print_summary` for a summary dict ``s`` (as in summary.json)."""
    final, base = s["final"] or {}, s["baseline"]
    mode = "all-to-all" if s["network"] is None else (
        f"{s['network']['graph']} graph, {s['network']['rounds_per_step']} round(s)/step")
    angles = final.get("angles_deg")
    if angles is not None and len(angles) > MAX_ANGLES_SHOWN:
        angles_text = f"{len(angles)} pairs, from {min(angles):.2f} to {max(angles):.2f}"
    else:
        angles_text = "n/a" if angles is None else " ".join(_fmt(a, ".2f") for a in angles)
    lines = [
        f"{s['scenario']} [{s['engine']}, {mode}]: {s['status']}"
        + (f" ({s['reason']})" if s["reason"] else ""),
        f"  optimality error {_fmt(final.get('optimality_error'))}"
        f"  (lower bound {final.get('lower_bound', s['lower_bound']):.6g}, k0 = {final.get('k0', s['k0'])}"
        + (f", {final['n']} survivors of {s['n']}" if final.get("n", s["n"]) != s["n"] else "") + "),"
        f"  V_E {_fmt(final.get('constraint_residual'))}",
        f"  angles at the target (deg): {angles_text}",
        f"  consensus error {_fmt(final.get('consensus_error'))}",
        f"  steps to 1e-6: {_fmt(s['steps_to_1e-6'], 'd')} (baseline {_fmt(base['steps_to_1e-6'], 'd')}),"
        f" {s['steps']} steps in {_fmt(s['timing'].get('wall_s'), '.2f')} s",
        f"  results: {out}",
    ]
    return "\n".join(lines)
