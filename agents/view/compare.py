"""``swarm compare RUN_DIR RUN_DIR...``: several runs' errors on one figure, and their key numbers.

Writes, in ``--out DIR`` (default: the current folder), ``compare.csv`` (one row per run,
:data:`COLUMNS`) and ``compare.png`` (optimality error and, for runs that have one, the
consensus error per step, every run on one log axis), and prints the table.
"""

import csv
import io
import os
from pathlib import Path

import numpy as np

from agents.view.folder import load_run

__all__ = ["COLUMNS", "compare", "compare_rows"]

#: The columns of compare.csv.
COLUMNS = ("run", "scenario", "status", "engine", "graph", "estimator", "m", "n", "dim", "steps",
           "steps_to_1e-6", "baseline_steps_to_1e-6", "final_optimality_error",
           "final_consensus_error", "wall_s", "rounds_per_s", "path")
#: The columns of the terminal table (a subset, with short headers).
SHOWN = (("run", "run"), ("engine", "engine"), ("graph", "graph"), ("estimator", "estimator"),
         ("m", "m"), ("status", "status"), ("steps_to_1e-6", "to 1e-6"),
         ("final_optimality_error", "final opt. err"), ("final_consensus_error", "final cons. err"),
         ("wall_s", "wall s"))
#: Errors at or below this are drawn at this value on the log axes.
FLOOR = 1e-16
#: Optimality errors below this many ulps of a run's bound are round-off (as agents.results.plots draws them).
ROUND_OFF_ULPS = 4.0


def compare_rows(runs):
    """Return one dict per :class:`~agents.view.folder.RunFolder`, keyed by :data:`COLUMNS`."""
    rows = []
    for run in runs:
        s = run.summary
        net = s.get("network") or {}
        final = s.get("final") or {}
        timing = s.get("timing") or {}
        rows.append({
            "run": run.name, "scenario": s.get("scenario"), "status": s.get("status"),
            "engine": s.get("engine"), "graph": net.get("graph", "all-to-all"),
            "estimator": net.get("estimator"), "m": net.get("rounds_per_step", 1 if not net else None),
            "n": s.get("n"), "dim": s.get("dim"), "steps": s.get("steps"),
            "steps_to_1e-6": s.get("steps_to_1e-6"),
            "baseline_steps_to_1e-6": (s.get("baseline") or {}).get("steps_to_1e-6"),
            "final_optimality_error": final.get("optimality_error"),
            "final_consensus_error": final.get("consensus_error"),
            "wall_s": timing.get("wall_s"), "rounds_per_s": timing.get("rounds_per_s"),
            "path": str(run.path), "lower_bound": s.get("lower_bound"),
        })
    return rows


def _cell(value):
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def format_table(rows):
    """Return the terminal table of ``rows`` (aligned columns)."""
    cells = [[head for _, head in SHOWN]] + [[_cell(r[key]) for key, _ in SHOWN] for r in rows]
    widths = [max(len(c[k]) for c in cells) for k in range(len(SHOWN))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in cells)


def _csv_text(rows):
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for r in rows:
        writer.writerow("" if r[c] is None else (repr(r[c]) if isinstance(r[c], float) else r[c])
                        for c in COLUMNS)
    return buf.getvalue()


def plot_compare(series, rows, path):
    """Draw every run's optimality (and consensus) error per step on shared log axes; return the figure.

    The two panels share their x range (the steps of the longest run). ``series`` holds each run's :meth:`~agents.view.folder.RunFolder.timeseries`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with_consensus = any(np.isfinite(ts.get("consensus_error", [np.nan])).any() for ts in series)
    panels = 2 if with_consensus else 1
    fig = Figure(figsize=(7.4, 3.3 * panels + 0.4), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(panels, 1, 1)]
    axes += [fig.add_subplot(panels, 1, k + 1, sharex=axes[0]) for k in range(1, panels)]
    for k, (ts, row) in enumerate(zip(series, rows)):
        label = _label(row)
        # Styles cycle too, so that runs with identical curves (two engines) stay visible.
        color, style = f"C{k % 10}", ("-", "--", "-.", ":")[k % 4]
        floor = ROUND_OFF_ULPS * np.finfo(float).eps * max(row["lower_bound"] or 1.0, 1.0)
        _semilog(axes[0], ts["step"], ts["optimality_error"], label, color, style, floor)
        if with_consensus:
            _semilog(axes[1], ts["step"], ts.get("consensus_error"), label, color, style)
    axes[0].text(0.99, 0.01, "errors below round-off (4 ulps of each bound) drawn at that level",
                 transform=axes[0].transAxes, ha="right", va="bottom", fontsize=6, color="0.4")
    axes[0].set_ylabel("optimality error ‖G‖² − bound (m⁻⁴)")
    scenarios = sorted({str(r["scenario"]) for r in rows})
    axes[0].set_title("compare: " + (", ".join(scenarios) if len(scenarios) <= 3 else f"{len(scenarios)} scenarios"),
                      fontsize=9)
    if with_consensus:
        axes[1].set_ylabel("consensus error max_i ‖Ĝ_i − G‖/‖G‖")
    for ax in axes:
        ax.set_xlabel("gradient step k")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    fig.savefig(path)
    return fig


def _label(row):
    text = f"{row['run']} ({row['engine']}, {row['graph']}"
    if row["estimator"]:
        text += f", {row['estimator']}, m={row['m']}"
    text += ")"
    return text if row["status"] == "completed" else f"{text} [{row['status']}]"


def _semilog(ax, steps, values, label, color, style, floor=FLOOR):
    if values is None:
        return
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values)
    if not ok.any():
        return
    ax.semilogy(np.asarray(steps)[ok], np.maximum(values[ok], floor), color=color, linestyle=style,
                linewidth=1.3, label=label)


def compare(run_dirs, *, out=".", plots=True, file=None):
    """Compare the results folders ``run_dirs``; write compare.csv (and .png) in ``out``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    agents.view.folder.BadRunDir
        If a folder is not a readable results folder (before anything is written).
    """
    runs = [load_run(d) for d in run_dirs]
    rows = compare_rows(runs)
    series = [run.timeseries() for run in runs] if plots else None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "compare.csv"]
    _write_atomic(written[0], _csv_text(rows).encode())
    if plots:
        tmp = out / f".compare.png.{os.getpid()}.tmp.png"
        plot_compare(series, rows, tmp)
        os.replace(tmp, out / "compare.png")
        written.append(out / "compare.png")
    print(format_table(rows), file=file)
    print("wrote " + ", ".join(str(p.resolve()) for p in written), file=file)
    return written


def _write_atomic(path, data):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
