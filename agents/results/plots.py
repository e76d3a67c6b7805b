"""The PNG plots of a run: trajectories around the target and optimality error per step.

They mirror the paper's Figs. 4 and 5. Figures are drawn with matplotlib's Agg canvas
directly (no pyplot, no display, no global figure state).
"""

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from agents.results.colors import MAX_PATHS, SensorColors, path_steps, shown_paths
from consensus.problem.bounds import lower_bound

__all__ = ["ERROR_FLOOR", "ROUND_OFF_ULPS", "lines", "plot_errors", "plot_trajectories"]

#: Above this many altitude planes only the lowest and the highest are outlined.
MAX_PLANES = 6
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
    if sc.all_to_all:
        mode = "all-to-all"
    else:
        net = sc["network"]
        mode = f"{net['graph']} graph, {net['rounds_per_step']} round(s)/step, {net['estimator']}"
    text = f"{sc.name}: {sc.n} sensors in {sc.dim}D\n{result.engine} engine, {mode}"
    if result.status != "completed":
        text += f"\n{result.status}: {result.reason}"
    return text


def _paths(history):
    if history is None or len(history.positions) == 0:
        return None
    return np.asarray(history.positions, dtype=float)


def plot_trajectories(result, path):
    """Write the sensor trajectories around the target (2D or 3D axes) to ``path``; return the figure.

    Above :data:`~agents.results.colors.MAX_PATHS` sensors only every k-th sensor's path
    (and final bearing) is drawn, every start and final position always; the sensors are
    coloured as :class:`~agents.results.colors.SensorColors` says, with its colour bar.
    """
    sc = result.scenario
    swarm, baseline = _paths(result.swarm), _paths(result.baseline)
    if baseline is not None and swarm is not None and result.baseline is result.swarm:
        baseline = None
    if swarm is None:  # nothing was recorded: show where the sensors were to start
        swarm = sc.positions[None, :, :]
    fig = _new_figure((8.4, 6.0) if sc.dim == 3 else (7.6, 5.6))
    if sc.dim == 3:
        ax = fig.add_subplot(projection="3d")
        ax.view_init(elev=22, azim=-60)
    else:
        ax = fig.add_subplot()
        _draw_ellipse(ax, sc)
    _draw_links(ax, sc, swarm, _departed(result))
    colors = _draw_paths(ax, sc, swarm, baseline, _departed(result), _true_target(result))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if sc.dim == 3:
        ax.set_zlabel("z (m)")
        _equal_3d(ax, swarm, sc.target)
        _draw_altitude_planes(ax, sc, swarm)
    else:
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    fig.suptitle(_title(result), fontsize=9)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=7)
    if colors is not None:
        colors.colorbar(fig, ax)
    fig.savefig(path)
    return fig


def _true_target(result):
    """Return the true target's path of a tracking run, shape (K, d), or None (a static target)."""
    moving = getattr(result, "records", {}).get("moving")
    truth = None if moving is None else getattr(moving, "truth", None)
    return None if truth is None or len(truth) == 0 else np.asarray(truth, dtype=float)


def _draw_paths(ax, sc, swarm, baseline, departed=frozenset(), truth=None):
    """Draw the paths (every k-th of many), every start and end, the final bearings; return the colours."""
    p = sc.target if truth is None else truth[-1]  # a moving target: bearings to where it ended
    if truth is not None:
        ax.plot(*truth.T, color="k", linewidth=1.2, label="target path (true)")
    ax.plot(*p, marker="*", color="red", markersize=14, linestyle="none",
            label="target" if truth is None else "target at the end", zorder=5)
    if swarm is None:
        return None
    colors = SensorColors(sc.n, sc["sensors"].get("sigmas"))
    shown, rows = shown_paths(sc.n), path_steps(len(swarm))
    if colors.mappable is None:  # a few sensors: one legend entry each
        for i in shown:
            ax.plot(*swarm[rows, i].T, color=colors.rgba[i], linewidth=1.8, label=f"sensor {i}")
    else:
        label = "paths" if len(shown) == sc.n else f"paths of {len(shown)} of {sc.n} sensors (every {shown[1]}th)"
        lines(ax, swarm[rows][:, shown].transpose(1, 0, 2), colors=colors.rgba[shown], linewidth=1.4,
               label=label)
    for row, style, label in ((swarm[0], dict(facecolors="white", marker="o"), "start"),
                              (swarm[-1], dict(facecolors=colors.rgba, marker="s"), "end")):
        ok = np.isfinite(row).all(axis=1)
        style = {k: (v[ok] if isinstance(v, np.ndarray) else v) for k, v in style.items()}
        ax.scatter(*row[ok].T, edgecolors=colors.rgba[ok], s=30 if sc.n <= MAX_PATHS else 14, zorder=4,
                   label=label, **({"depthshade": False} if sc.dim == 3 else {}), **style)
    ends = [i for i in shown if np.isfinite(swarm[-1, i]).all() and i not in departed]
    if ends:
        lines(ax, [np.stack([p, swarm[-1, i]]) for i in ends], colors=colors.rgba[ends],
               linestyle=(0, (4, 2)), linewidth=1.0, label="final bearing")
    if baseline is not None:  # on top, thin and black, so that it shows where it differs
        base_rows = path_steps(len(baseline))
        lines(ax, baseline[base_rows][:, shown].transpose(1, 0, 2), colors="k", linestyle=(0, (2, 2)),
               linewidth=0.9, label="baseline (all-to-all)")
    return colors


def lines(ax, segments, **style):
    """Add one line collection of ``segments`` (polylines) to ``ax``, 2D or 3D; return it."""
    if getattr(ax, "name", "") == "3d":
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        col = Line3DCollection(list(segments), **style)
        ax.add_collection3d(col)
    else:
        col = LineCollection(list(segments), **style)
        ax.add_collection(col)
    return col


def _departed(result):
    """Return the sensors that left the run (``faults.departed``), as a set of ids."""
    return {gone["agent"] for gone in (result.extra.get("faults") or {}).get("departed") or []}


def _draw_links(ax, sc, swarm, departed=frozenset()):
    """Draw the communication graph's edges at the start and at the end placement.

    At the end, only the links among the sensors still in the run.
    """
    if sc.all_to_all or swarm is None:
        return
    edges = np.array(sorted(tuple(sorted(e)) for e in sc.graph().edges), dtype=int).reshape(-1, 2)
    for k, (placement, style, label) in enumerate(((swarm[0], dict(colors="0.6", linestyle=":", linewidth=0.9),
                                                    "links at start"),
                                                   (swarm[-1], dict(colors="0.35", linestyle="-", linewidth=0.7),
                                                    "links at end"))):
        if k == 1 and len(swarm) == 1:
            return
        kept = edges if k == 0 else edges[[not departed & set(e) for e in edges.tolist()]]
        segments = placement[kept]  # shape (edges, 2, d)
        segments = segments[np.isfinite(segments).all(axis=(1, 2))]
        if len(segments):
            lines(ax, segments, zorder=0.5, label=label, **style)


def _draw_ellipse(ax, sc):
    con = sc["constraint"]
    if con["kind"] != "ellipse":
        return
    t = np.linspace(0.0, 2.0 * np.pi, 361)
    (cx, cy), (a, b) = con["center"], con["semi_axes"]
    ax.plot(cx + a * np.cos(t), cy + b * np.sin(t), color="0.5", linewidth=1.0, label="ellipse")


def _draw_altitude_planes(ax, sc, swarm):
    """Outline each altitude plane at the axes' extent, coloured as the sensors it holds.

    Outlines (and one faint fill for the lowest plane) keep a stack of planes readable;
    each is labelled with its altitude. Above :data:`MAX_PLANES` planes only the lowest
    and the highest are outlined.
    """
    if sc["constraint"]["kind"] != "altitude" or swarm is None:
        return
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    altitudes = list(sc["sensors"]["altitudes"])
    levels = sorted(set(altitudes))
    label = "altitude planes" if len(levels) <= MAX_PLANES else f"lowest and highest of {len(levels)} altitudes"
    for k, z in enumerate(levels if len(levels) <= MAX_PLANES else [levels[0], levels[-1]]):
        holders = [i for i, a in enumerate(altitudes) if a == z]
        color = f"C{holders[0] % 10}" if len(holders) == 1 and len(altitudes) <= MAX_PATHS else "0.45"
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], [z] * 5, color=color, linewidth=0.7,
                alpha=0.8, zorder=0, label=label if k == 0 else None)
        ax.text(x0, y1, z, f"z = {z:g} m ", color=color, fontsize=6.5, va="center", ha="right")
    xx, yy = np.meshgrid([x0, x1], [y0, y1])
    ax.plot_surface(xx, yy, np.full_like(xx, levels[0]), color="0.5", alpha=0.06, linewidth=0)


def _equal_3d(ax, swarm, p):
    pts = np.vstack([p[None, :]] + ([] if swarm is None else [swarm.reshape(-1, 3)]))
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * max(float(np.max(hi - lo)), 1e-3)
    lo, hi = lo - pad, hi + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(np.maximum(hi - lo, 1e-3 * max(float(np.max(hi - lo)), 1.0)))


def plot_errors(result, path, consensus=None):
    """Write the optimality error per step (log scale, swarm beside baseline) to ``path``.

    With ``consensus`` (the per-step consensus error of a distributed run) a second panel
    shows it, on the same x range. Returns the figure.
    """
    panels = 1 if consensus is None else 2
    fig = _new_figure((6.4, 3.4 * panels))
    axes = [fig.add_subplot(panels, 1, 1)]
    axes += [fig.add_subplot(panels, 1, k + 1, sharex=axes[0]) for k in range(1, panels)]
    ax = axes[0]
    sc = result.scenario
    floor = ROUND_OFF_ULPS * np.finfo(float).eps * max(lower_bound(sc.c, sc.dim), 1.0)
    swarm_label = "swarm" if result.baseline is not result.swarm else "all-to-all"
    if result.baseline is not None and result.baseline is not result.swarm:
        _semilog(ax, result.baseline.optimality_error, "baseline (all-to-all)", "k--", floor)
    if result.swarm is not None:
        _semilog(ax, result.swarm.optimality_error, swarm_label, "C0-", floor)
    ax.axhline(floor, color="0.6", linestyle=":", linewidth=1.0, label="round-off level")
    ax.set_ylabel("optimality error ‖G‖² − bound (m⁻⁴)")
    ax.set_title(_title(result), fontsize=9)
    if consensus is not None:
        _semilog(axes[1], consensus, "swarm: max_i ‖Ĝ_i − G‖_F / ‖G‖_F", "C3-")
        axes[1].set_ylabel("consensus error (relative)")
    for k, gone in enumerate((result.extra.get("faults") or {}).get("departed") or []):
        for a in axes:  # where an agent left the run
            a.axvline(gone["step"], color="0.4", linestyle="-.", linewidth=0.9,
                      label=f"agent {gone['agent']} left" if k < 3 else None)
    for a in axes:
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.set_xlabel("gradient step k")
        a.grid(True, which="both", alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.savefig(path)
    return fig


def _semilog(ax, values, label, style, floor=ERROR_FLOOR):
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return
    marker = "o" if values.size == 1 else None  # a run of 0 steps: its one point, not an empty line
    ax.semilogy(np.arange(values.size), np.maximum(values, floor), style, label=label,
                linewidth=1.3, marker=marker)
