"""The PNG plots of a run: trajectories around the target and optimality error per step.

They mirror the paper's Figs. 4 and 5. Figures are drawn with matplotlib's Agg canvas
directly (no pyplot, no display, no global figure state).
"""

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from consensus.bounds import lower_bound

__all__ = ["ERROR_FLOOR", "ROUND_OFF_ULPS", "plot_errors", "plot_trajectories"]

#: With more sensors than this the legend has one entry for all of them.
MAX_LEGEND_SENSORS = 10
#: Consensus errors at or below this (exact zeros) are drawn at this value on log axes.
ERROR_FLOOR = 1e-16
#: Optimality errors below this many ulps of the lower bound are round-off, drawn at that level.
ROUND_OFF_ULPS = 4.0


def _new_figure(size):
    fig = Figure(figsize=size, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _title(result):
    sc = result.scenario
    mode = "all-to-all" if sc.all_to_all else f"{sc['network']['graph']} graph"
    text = f"{sc.name} ({result.engine}, {mode})"
    if result.status != "completed":
        text += f"\n{result.status}: {result.reason}"
    return text


def _paths(history):
    if history is None or len(history.positions) == 0:
        return None
    return np.asarray(history.positions, dtype=float)


def plot_trajectories(result, path):
    """Write the sensor trajectories around the target (2D or 3D axes) to ``path``."""
    sc = result.scenario
    swarm, baseline = _paths(result.swarm), _paths(result.baseline)
    if baseline is not None and swarm is not None and result.baseline is result.swarm:
        baseline = None
    if swarm is None:  # nothing was recorded: show where the sensors were to start
        swarm = sc.positions[None, :, :]
    fig = _new_figure((7.6, 5.6))
    if sc.dim == 3:
        ax = fig.add_subplot(projection="3d")
        _draw_altitude_planes(ax, sc, swarm)
    else:
        ax = fig.add_subplot()
        _draw_ellipse(ax, sc)
    _draw_paths(ax, sc, swarm, baseline)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if sc.dim == 3:
        ax.set_zlabel("z")
        _equal_3d(ax, swarm, sc.target)
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    fig.suptitle(_title(result), fontsize=9)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=7)
    fig.savefig(path)


def _draw_paths(ax, sc, swarm, baseline):
    p = sc.target
    ax.plot(*p, marker="*", color="red", markersize=14, linestyle="none", label="target")
    if swarm is None:
        return
    colors = [f"C{i % 10}" for i in range(sc.n)]
    for i in range(sc.n):
        if baseline is not None:
            ax.plot(*baseline[:, i].T, color=colors[i], linestyle="--", linewidth=0.8, alpha=0.5,
                    label="baseline (all-to-all)" if i == 0 else None)
        label = f"sensor {i}" if sc.n <= MAX_LEGEND_SENSORS else ("sensors" if i == 0 else None)
        ax.plot(*swarm[:, i].T, color=colors[i], linewidth=1.5, label=label)
        ax.plot(*swarm[0, i], marker="o", markerfacecolor="white", color=colors[i], linestyle="none",
                label="start" if i == 0 else None)
        ax.plot(*swarm[-1, i], marker="s", color=colors[i], linestyle="none",
                label="end" if i == 0 else None)
        if np.isfinite(swarm[-1, i]).all():
            ax.plot(*np.stack([p, swarm[-1, i]]).T, color=colors[i], linestyle=":", linewidth=0.8)


def _draw_ellipse(ax, sc):
    con = sc["constraint"]
    if con["kind"] != "ellipse":
        return
    t = np.linspace(0.0, 2.0 * np.pi, 361)
    (cx, cy), (a, b) = con["center"], con["semi_axes"]
    ax.plot(cx + a * np.cos(t), cy + b * np.sin(t), color="0.5", linewidth=1.0, label="ellipse")


def _draw_altitude_planes(ax, sc, swarm):
    if sc["constraint"]["kind"] != "altitude" or swarm is None:
        return
    finite = swarm[np.isfinite(swarm).all(axis=2)]
    if finite.size == 0:
        return
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    xx, yy = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])
    for level in sorted(set(sc["sensors"]["altitudes"])):
        ax.plot_surface(xx, yy, np.full_like(xx, level), color="0.6", alpha=0.12, linewidth=0)


def _equal_3d(ax, swarm, p):
    pts = np.vstack([p[None, :]] + ([] if swarm is None else [swarm.reshape(-1, 3)]))
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ax.set_box_aspect(np.maximum(hi - lo, 1e-3 * max(float(np.max(hi - lo)), 1.0)))


def plot_errors(result, path, consensus=None):
    """Write the optimality error per step (log scale, swarm beside baseline) to ``path``.

    With ``consensus`` (the per-step consensus error of a distributed run) a second panel
    shows it.
    """
    panels = 1 if consensus is None else 2
    fig = _new_figure((6.4, 3.4 * panels))
    axes = [fig.add_subplot(panels, 1, k + 1) for k in range(panels)]
    ax = axes[0]
    sc = result.scenario
    floor = ROUND_OFF_ULPS * np.finfo(float).eps * max(lower_bound(sc.c, sc.dim), 1.0)
    swarm_label = "swarm" if result.baseline is not result.swarm else "all-to-all"
    if result.baseline is not None and result.baseline is not result.swarm:
        _semilog(ax, result.baseline.optimality_error, "baseline (all-to-all)", "k--", floor)
    if result.swarm is not None:
        _semilog(ax, result.swarm.optimality_error, swarm_label, "C0-", floor)
    ax.axhline(floor, color="0.6", linestyle=":", linewidth=1.0, label="round-off level")
    ax.set_ylabel("optimality error  ||G||² − bound")
    ax.set_title(_title(result), fontsize=9)
    if consensus is not None:
        _semilog(axes[1], consensus, "max_i ||Ĝ_i − G|| / ||G||", "C3-")
        axes[1].set_ylabel("consensus error")
    for a in axes:
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.set_xlabel("step k")
        a.grid(True, which="both", alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.savefig(path)


def _semilog(ax, values, label, style, floor=ERROR_FLOOR):
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return
    ax.semilogy(np.arange(values.size), np.maximum(values, floor), style, label=label,
                linewidth=1.3)
