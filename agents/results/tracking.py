"""The results of a tracking run: the ``tracking`` summary block, ``tracking.csv`` and plots.

The block reaches ``summary.json`` through ``RunResult.extra["tracking"]``; the files are
written by :func:`write_tracking_files`, which the common results writer calls for every
run (it does nothing for a run without tracking records).

Per run (``moving``, ``stationary``, ``all_to_all``): ``rmse`` of the position estimate
over every time step (m), ``final_error`` (m), ``mean_optimality_error`` (the optimality
error of the measuring placement about the TRUE target, averaged over the time steps),
``mean_nees`` and the final truth, estimate, ``tr(P)`` and angles at the true target.

With ``tracking.fusion = "consensus"`` the ``moving`` run is every sensor's own filter
(:class:`~consensus.tracking.fusion.ConsensusTrackingRecord`): its numbers are those of
the mean of the sensors' estimates, plus ``per_sensor_rmse``, ``per_sensor_mean_nees``,
``disagreement`` (:func:`consensus.tracking.metrics.consensus_metrics`) and ``departures``;
a ``central`` run (Algorithm 1's EKF with the dac law over the same graph, the same noise)
is the comparison, and ``tracking.csv`` gets every sensor's estimate.
"""

import csv
import io
import os
from pathlib import Path

import numpy as np

from agents.results.atomic import write_atomic
from consensus.tracking.ekf import nees
from consensus.tracking.metrics import consensus_metrics, disagreement_series
from consensus.problem.placement import PlacementError, pairwise_angles
from consensus.tracking.central import AllToAll, Dac, Still, tracking_metrics
from scenarios.tracking_schema import tracking_spec

__all__ = ["LABELS", "run_block", "tracking_block", "tracking_movers", "tracking_rows", "write_tracking_files"]

#: The runs of a tracking result, in the order of the CSV columns and the legends
#: (``central`` only in a consensus-fusion run).
LABELS = ("moving", "central", "stationary", "all_to_all")
AXES = "xyz"


def tracking_movers(scenario):
    """Return ``{label: mover}`` of the runs (:data:`LABELS`) a tracking scenario asks for.

    ``moving`` is the swarm (the dac law over ``[network]``, else the all-to-all law),
    ``all_to_all`` the baseline (only with ``[network]``: without it the swarm is that run),
    ``stationary`` the sensors held still (with ``compare_stationary``). With
    ``tracking.fusion = "consensus"`` the swarm is not a central-filter run: the dac mover
    is the ``central`` comparison instead of ``moving``.
    """
    spec = tracking_spec(scenario)
    baseline = AllToAll(scenario["control"]["integrator"])
    movers = {"moving": baseline}
    if not scenario.all_to_all:
        net = scenario["network"]
        movers["moving"] = Dac(scenario.graph(), net["rounds_per_step"], net["weights"])
        movers["all_to_all"] = baseline
    if spec.compare_stationary:
        movers["stationary"] = Still()
    if spec.fusion == "consensus":
        movers["central"] = movers.pop("moving")
    return movers


def _distinct(records):
    """Return ``{label: record}`` without a baseline that is the moving run itself."""
    out = {k: records.get(k) for k in LABELS if records.get(k) is not None}
    if out.get("all_to_all") is out.get("moving"):
        out.pop("all_to_all", None)
    return out


def run_block(record, spec=None):
    """Return the summary numbers of one :class:`~consensus.tracking.central.TrackingRecord`.

    ``spec`` (the :class:`~scenarios.tracking_schema.TrackingSpec`) dates the departures of
    a consensus run in time steps and seconds.
    """
    block = {**tracking_metrics(record), "time_steps": len(record.t), "failure": record.failure or None}
    if len(record.t) == 0:
        return block
    err = record.estimate - record.truth
    try:
        angles = pairwise_angles(record.measured_from[-1], record.truth[-1])
    except PlacementError:
        angles = None
    block.update({
        "mean_nees": float(np.mean([nees(e, P) for e, P in zip(err, record.P)])),
        "final_truth": record.truth[-1],
        "final_estimate": record.estimate[-1],
        "final_trace_P": float(np.trace(record.P[-1])),
        "final_angles_deg": angles,
    })
    if getattr(record, "sensor_estimate", None) is not None:
        block.update(consensus_metrics(record))
        # who left, and the first time step whose fusion it missed
        g, dt = (spec.gradient_steps, spec.dt) if spec is not None else (1, None)
        block["departures"] = [{"agent": int(i), "gradient_step": int(step), "time_step": int(step // g),
                                "t": None if dt is None else round((step // g) * dt, 9)}
                               for i, step in sorted(record.departures.items())]
        block["lost_messages"] = int(record.lost)
    return block


def tracking_block(scenario, spec, records):
    """Return the ``tracking`` block of ``summary.json`` (plain values and arrays)."""
    runs = _distinct(records)
    block = {
        "motion": scenario["tracking"]["motion"],
        "dt": spec.dt,
        "time_steps": spec.steps,
        "duration": scenario["tracking"]["duration"],
        "gradient_steps_per_update": spec.gradient_steps,
        "process_noise": spec.process_noise,
        "process_model": spec.process_model,
        "initial_estimate": spec.initial_estimate,
        "optimality_error_about": "true target",
        "fusion": spec.fusion,
    }
    if spec.fusion == "consensus":
        block["consensus"] = spec.consensus
    if spec.update != "ekf":  # the default EKF's summaries keep their fields
        block["update"] = spec.update
    for label in LABELS:
        if label in runs or label != "central":
            block[label] = run_block(runs[label], spec) if label in runs else None
    if block.get("central") and block["moving"] and block["central"]["rmse"] and block["moving"]["rmse"] is not None:
        block["rmse_ratio_to_central"] = block["moving"]["rmse"] / block["central"]["rmse"]
    moving, still = block["moving"], block["stationary"]
    if moving and still and moving["rmse"] is not None and still["rmse"]:
        block["rmse_reduction"] = 1.0 - moving["rmse"] / still["rmse"]
    return block


def tracking_rows(records, dim):
    """Return the header and rows of ``tracking.csv``: one row per time step.

    A consensus-fusion run adds every sensor's own estimate (``sensor<i>_x`` ...) and the
    ``disagreement`` max_i ||x_i - mean_j x_j|| of that time step.
    """
    runs = _distinct(records)
    axes = AXES[:dim]
    header = ["t"] + [f"true_{a}" for a in axes]
    for label in runs:
        header += [f"{label}_{a}" for a in axes]
        header += [f"{label}_error", f"{label}_trace_P", f"{label}_optimality_error"]
    own = runs.get("moving")
    own = own if getattr(own, "sensor_estimate", None) is not None and len(own.t) else None
    if own is not None:
        header += [f"sensor{i}_{a}" for i in range(own.sensor_estimate.shape[1]) for a in axes]
        header.append("disagreement")
        spread = disagreement_series(own)
    longest = max(runs.values(), key=lambda r: len(r.t))
    rows = []
    for k in range(len(longest.t)):
        row = [float(longest.t[k]), *map(float, longest.truth[k])]
        for rec in runs.values():
            row += _cells(rec, k, dim)
        if own is not None:
            inside = k < len(own.t)
            row += own.sensor_estimate[k].ravel().tolist() if inside else [None] * own.sensor_estimate[0].size
            row.append(float(spread[k]) if inside else None)
        rows.append(row)
    return header, rows


def _cells(rec, k, dim):
    if k >= len(rec.t):
        return [None] * (dim + 3)
    est = rec.estimate[k]
    return [*map(float, est), float(np.linalg.norm(est - rec.truth[k])),
            float(np.trace(rec.P[k])), float(rec.optimality_error[k])]



def write_tracking_files(result, out, plots=True):
    """Write ``tracking.csv`` (and the two tracking plots); return the names written.

    Returns ``[]`` for a result without tracking records.
    """
    records = getattr(result, "records", None) or {}
    runs = _distinct(records)
    if "moving" not in runs or len(runs["moving"].t) == 0:
        return []
    out = Path(out)
    header, rows = tracking_rows(records, result.scenario.dim)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)  # None as an empty cell, a float as its repr
    write_atomic(out / "tracking.csv", buf.getvalue())
    names = ["tracking.csv"]
    if plots:
        for name, draw in (("tracking_paths.png", plot_tracking_paths),
                           ("tracking_error.png", plot_tracking_error)):
            tmp = out / f".{name}.{os.getpid()}.tmp.png"
            draw(result, runs, tmp)
            os.replace(tmp, out / name)
            names.append(name)
    return names


def _figure(size):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_tracking_paths(result, runs, path):
    """Draw the paths of the target, its estimates and the sensors (the paper's Fig. 6).

    The sensors are coloured and their paths thinned as in :func:`agents.results.plots.plot_trajectories`.
    """
    from agents.results.colors import MAX_PATHS, SensorColors, path_steps, shown_paths
    from agents.results.plots import lines

    sc = result.scenario
    fig = _figure((6.6, 5.6))
    ax = fig.add_subplot(projection="3d") if sc.dim == 3 else fig.add_subplot()
    moving = runs["moving"]
    ax.plot(*moving.truth.T, color="k", linewidth=2.0, label="target")
    ax.plot(*moving.estimate.T, color="C3", linewidth=0.9,
            label="mean of the sensors' estimates" if hasattr(moving, "sensor_estimate") else "estimate (moving sensors)")
    colors = SensorColors(sc.n, sc["sensors"].get("sigmas"))
    shown, rows = shown_paths(sc.n), path_steps(len(moving.positions))
    own = getattr(moving, "sensor_estimate", None)
    if own is not None:  # consensus fusion: every sensor's own estimate, beside their mean
        lines(ax, own[path_steps(len(own))][:, shown].transpose(1, 0, 2), colors=colors.rgba[shown],
              linewidth=0.4, alpha=0.8, label="sensors' own estimates")
    if "stationary" in runs:
        ax.plot(*runs["stationary"].estimate.T, color="0.55", linewidth=0.8, linestyle="--",
                label="estimate (stationary sensors)")
    for i in shown if colors.mappable is None else ():  # a few sensors: a legend entry each
        ax.plot(*moving.positions[rows, i].T, color=colors.rgba[i], linewidth=1.5, label=f"sensor {i}")
    if colors.mappable is not None:
        lines(ax, moving.positions[rows][:, shown].transpose(1, 0, 2), colors=colors.rgba[shown], linewidth=1.5,
              label="sensors" if len(shown) == sc.n else f"{len(shown)} of {sc.n} sensors")
    for row, face, label in ((moving.positions[0], "white", "start (= stationary)"),
                             (moving.positions[-1], colors.rgba, "end")):
        ax.scatter(*row.T, marker="o" if label != "end" else "s", facecolors=face, edgecolors=colors.rgba,
                   s=30 if sc.n <= MAX_PATHS else 14, label=label, **({"depthshade": False} if sc.dim == 3 else {}))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if sc.dim == 3:
        ax.set_zlabel("z (m)")
    else:
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
    fig.suptitle(f"{sc.name}: target tracking ({result.engine})", fontsize=9)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=3, fontsize=7)
    colors.colorbar(fig, ax)
    fig.savefig(path)


def plot_tracking_error(result, runs, path):
    """Draw the estimate per axis, the estimation error and the optimality error over time."""
    dim = result.scenario.dim
    moving = runs["moving"]
    spread = getattr(moving, "sensor_estimate", None) is not None
    panels = dim + 2 + spread
    fig = _figure((6.6, 1.9 * panels))
    axes = [fig.add_subplot(panels, 1, k + 1) for k in range(panels)]
    styles = {"moving": ("C3", "-"), "stationary": ("0.45", "--"), "all_to_all": ("C2", ":"),
              "central": ("C0", "-.")}
    for a in range(dim):
        axes[a].plot(moving.t, moving.truth[:, a], color="k", linewidth=1.6, label="target")
        axes[a].set_ylabel(f"{AXES[a]} (m)")
    for label, rec in runs.items():
        color, line = styles[label]
        for a in range(dim):
            axes[a].plot(rec.t, rec.estimate[:, a], color=color, linestyle=line, linewidth=0.9,
                         label=label.replace("_", "-"))
        axes[dim].plot(rec.t, np.linalg.norm(rec.estimate - rec.truth, axis=1), color=color,
                       linestyle=line, label=label.replace("_", "-"))
        axes[dim + 1].semilogy(rec.t, np.maximum(rec.optimality_error, 1e-16), color=color,
                               linestyle=line, label=label.replace("_", "-"))
    if spread:
        axes[-1].plot(moving.t, disagreement_series(moving), color="C3",
                      label="max_i ||x̂_i − mean_j x̂_j||")
        axes[-1].set_ylabel("disagreement (m)")
        axes[-1].legend(fontsize=7, loc="upper right")
    axes[dim].set_ylabel("||p̂ − p|| (m)")
    axes[dim + 1].set_ylabel("optimality error\n(about true target)")
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, loc="upper left")
    axes[dim].legend(fontsize=7, loc="upper right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{result.scenario.name}: estimation with moving and stationary sensors", fontsize=9)
    fig.savefig(path)
