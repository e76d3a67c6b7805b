"""The figures of a sweep: steps to 1e-6 against rho, every run's optimality error, and per
varied key the steps ratio (the swarm's steps to 1e-6 over the all-to-all baseline's)."""

import csv
import json
import math
import re
from pathlib import Path

import matplotlib

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from agents.results.atomic import write_atomic

__all__ = ["draw_sweep", "ratio_plot_name"]

MARKERS = "osD^v<>pPhX*"
#: Optimality errors at or below this are drawn at this value on the log axis.
FLOOR = 1e-16


def _figure():
    fig = Figure(figsize=(7.0, 4.6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _float(text):
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _graph_of(run):
    """Return the graph kind of a run's folder (its summary), or "all-to-all"."""
    try:
        with open(Path(run) / "summary.json") as fh:
            network = json.load(fh).get("network")
    except (OSError, ValueError, TypeError):
        return None
    return "all-to-all" if network is None else network.get("graph")


def draw_sweep(out, keys, rows):
    """Draw ``steps_vs_rho.png`` and ``optimality_error.png`` into ``out``; return the names drawn.

    ``rows`` is ``[(values, row), …]`` with ``values`` the combination's ``{key: text}``.
    """
    done = [(values, row) for values, row in rows if row.get("status") == "completed" and row.get("run")]
    if not done:
        return []
    out = Path(out)
    _steps_vs_rho(out / "steps_vs_rho.png", done)
    _error_curves(out / "optimality_error.png", keys[0], done)
    names = ["steps_vs_rho.png", "optimality_error.png"]
    for key in keys:
        names.append(ratio_plot_name(key))
        _ratio_vs_key(out / names[-1], key, keys, done)
    return names


def ratio_plot_name(key):
    """Return the file name of the steps-ratio plot of a varied key.

    Examples
    --------
    >>> ratio_plot_name("network.rounds_per_step")
    'steps_ratio_vs_network.rounds_per_step.png'
    """
    return f"steps_ratio_vs_{re.sub(r'[^A-Za-z0-9._-]+', '_', key)}.png"


def _order(values):
    """Return the distinct value texts in order: numbers by value, then the rest as given."""
    distinct = list(dict.fromkeys(values))
    return sorted(distinct, key=lambda v: (_float(v) is None, _float(v) or 0.0, distinct.index(v)))


def _ratio_vs_key(path, key, keys, done):
    """Draw the steps ratio against ``key``, one line per value of the other varied keys."""
    fig = _figure()
    ax = fig.add_subplot()
    xs = _order([values[key] for values, _ in done])
    others = [k for k in keys if k != key]
    lines = {}
    for values, row in done:
        ratio = _float(row.get("steps_ratio"))
        if ratio is not None:
            label = ", ".join(f"{k}={values[k]}" for k in others) or "every run"
            lines.setdefault(label, []).append((xs.index(values[key]), ratio))
    for k, (label, points) in enumerate(lines.items()):
        px, py = zip(*sorted(points))
        ax.plot(px, py, marker=MARKERS[k % len(MARKERS)], label=label, alpha=0.85)
    ax.axhline(1.0, color="black", ls="--", lw=1.0, label="the all-to-all baseline")
    ax.set_xticks(range(len(xs)), xs)
    ax.set_xlabel(key)
    ax.set_ylabel("steps to 1e-6 / the baseline's (dimensionless)")
    ax.set_title(f"Sweep: rounds needed against {key}, relative to all-to-all")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    _save(fig, path)


def _save(fig, path):
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    write_atomic(path, tmp.read_bytes())
    tmp.unlink()


def _steps_vs_rho(path, done):
    fig = _figure()
    ax = fig.add_subplot()
    groups = {}
    for _, row in done:
        rho, steps = _float(row.get("rho")), _float(row.get("steps_to_1e-6"))
        if rho is not None and steps is not None:
            groups.setdefault(_graph_of(row["run"]) or "?", []).append((rho, steps))
    for k, (graph, points) in enumerate(sorted(groups.items())):
        xs, ys = zip(*sorted(points))
        ax.plot(xs, ys, MARKERS[k % len(MARKERS)], label=graph, alpha=0.8)
    ax.set_xlabel("ρ = ‖W − 11ᵀ/n‖₂ (spectral rate of the weights, dimensionless)")
    ax.set_ylabel("gradient steps to an optimality error of 1e-6")
    ax.set_title("Sweep: steps to 1e-6 against ρ, one marker per graph kind")
    ax.grid(True, alpha=0.3)
    if groups:
        ax.legend(title="graph")
    _save(fig, path)


def _error_curves(path, colour_key, done):
    fig = _figure()
    ax = fig.add_subplot()
    levels = sorted({values[colour_key] for values, _ in done}, key=lambda v: (_float(v) is None, _float(v) or 0, v))
    cmap = matplotlib.colormaps["viridis"]
    colour = {v: cmap(i / max(len(levels) - 1, 1)) for i, v in enumerate(levels)}
    for values, row in done:
        steps, errors = [], []
        with open(Path(row["run"]) / "timeseries.csv", newline="") as fh:
            for rec in csv.DictReader(fh):
                e = _float(rec.get("optimality_error"))
                if e is not None:
                    steps.append(int(rec["step"]))
                    errors.append(max(e, FLOOR))
        ax.semilogy(steps, errors, color=colour[values[colour_key]], lw=0.9, alpha=0.7)
    for v in levels:
        ax.plot([], [], color=colour[v], label=v)
    ax.set_xlabel("gradient step")
    ax.set_ylabel("optimality error ‖G‖² − bound")
    ax.set_title(f"Sweep: optimality error of every run, coloured by {colour_key}")
    ax.legend(title=colour_key, fontsize="small")
    ax.grid(True, which="both", alpha=0.3)
    _save(fig, path)
