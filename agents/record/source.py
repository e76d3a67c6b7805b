"""A results folder read as the frames of a recording (:class:`FolderFrames`).

Everything comes from what the folder already holds (docs/results.md): the positions of
``trajectory.npz``, the figures of ``timeseries.csv`` (``optimality_error``,
``consensus_error``, ``constraint_residual`` as V_E, and ``edges`` / ``bytes`` when the table
has those columns), the links of ``summary.json`` (``network.edges``, or ``trajectory.npz``'s
``edges``; every pair for the all-to-all law), the scenario of ``scenario.toml`` and, for a
tracking run, the true target and the estimate of ``tracking.csv``.

The links of a step come from :meth:`FolderFrames.edges_at`: the fixed list, or for a range
run (``network.links = "range"``) the links of that step (``trajectory.npz``'s ``edge_pairs``
and ``edge_steps``, :meth:`agents.view.folder.RunFolder.link_record`).
"""

import csv
import itertools

import numpy as np

from agents.record.scene import Frame, Stage
from agents.view.folder import BadRunDir, load_run

__all__ = ["FolderFrames", "stage_of"]

#: timeseries.csv column -> figures field.
COLUMNS = {"optimality_error": "optimality_error", "consensus_error": "consensus_error",
           "constraint_residual": "V_E", "edges": "edges", "bytes": "bytes"}


def stage_of(scenario, extra_points=()):
    """Return the :class:`~agents.record.scene.Stage` of ``scenario`` (colours by σ, sizes, outline)."""
    from agents.results.colors import SensorColors

    n, d = scenario.n, scenario.dim
    pts = [np.asarray(scenario.positions, dtype=float), np.asarray(scenario.target, dtype=float).reshape(1, d)]
    pts += [np.asarray(p, dtype=float).reshape(-1, d) for p in extra_points]
    return Stage(n, d, SensorColors(n, scenario["sensors"].get("sigmas")).rgba, scenario["constraint"],
                 scenario["sensors"].get("altitudes"), np.concatenate(pts))


class FolderFrames:
    """The frames of one results folder, one per row of ``trajectory.npz``.

    Parameters
    ----------
    run_dir : str or path
    covariances : ndarray, shape (T, d, d), optional
        A tracking run's covariance of every time step (the run's own records); without it the
        ellipsoid is the sphere of the same trace (``tracking.csv`` has ``moving_trace_P`` only).

    Raises
    ------
    agents.view.folder.BadRunDir
        When the folder cannot be read as a run (one line).
    """

    def __init__(self, run_dir, covariances=None):
        self.run = run = load_run(run_dir)
        self.scenario = run.scenario()
        self.positions = run.trajectory()["positions"]
        self.series = run.timeseries()
        self.K = len(self.positions) - 1
        if self.K < 0:
            raise BadRunDir(f"{run_dir}: trajectory.npz holds no step")
        self.h = float(self.scenario["control"]["step"])
        self.target = np.asarray(run.summary.get("target") or self.scenario.target, dtype=float)
        self._edges = self._fixed_edges()
        self.links = run.link_record()
        self.tracking = self._tracking(covariances)
        extra = [self.positions.reshape(-1, self.scenario.dim)[:: max(1, self.positions.size // 3000)]]
        if self.tracking is not None:
            extra.append(self.tracking["truth"])
        self.stage = stage_of(self.scenario, extra)

    def _fixed_edges(self):
        net = self.run.summary.get("network")
        if net is None:  # the all-to-all law: every sensor hears every other
            return list(itertools.combinations(range(self.scenario.n), 2))
        if net.get("edges"):
            return [tuple(int(v) for v in e) for e in net["edges"]]
        arrays = self.run.trajectory()
        return [tuple(int(v) for v in e) for e in arrays.get("edges", np.empty((0, 2)))]

    def edges_at(self, k):
        """Return the links of step ``k``: the run's fixed graph, or a range run's links of that step."""
        if self.links is not None:
            return [(int(i), int(j)) for i, j in self.links.at(k)]
        return self._edges

    def _tracking(self, covariances):
        block = self.run.summary.get("tracking")
        path = self.run.path / "tracking.csv"
        if not block or not path.is_file():
            return None
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        header, body = rows[0], rows[1:]
        d = self.scenario.dim

        def cols(names):
            idx = [header.index(c) for c in names]
            return np.array([[float(r[k]) if r[k] != "" else np.nan for k in idx] for r in body], dtype=float)

        try:
            axes = "xyz"[:d]
            truth = cols([f"true_{a}" for a in axes])
            estimate = cols([f"moving_{a}" for a in axes])
            trace = cols(["moving_trace_P"])[:, 0]
            t = cols(["t"])[:, 0]
        except (ValueError, IndexError):
            raise BadRunDir(f"{self.run.path}: tracking.csv is not the table a tracking run writes") from None
        if covariances is None:
            covariances = trace[:, None, None] / d * np.eye(d)
        return {"truth": truth, "estimate": estimate, "P": np.asarray(covariances, dtype=float), "t": t,
                "dt": float(block.get("dt") or 1.0), "every": int(block.get("gradient_steps_per_update") or 1)}

    def _numbers(self):
        """Return ``{step: {field: value}}`` of timeseries.csv."""
        steps = self.series.get("step")
        if steps is None:
            return {}
        out = {}
        for r, k in enumerate(steps):
            out[int(k)] = {f: self.series[c][r] for c, f in COLUMNS.items() if c in self.series}
        return out

    def frames(self):
        """Yield the :class:`~agents.record.scene.Frame` of every step, in order."""
        numbers, tr = self._numbers(), self.tracking
        for k in range(self.K + 1):
            frame = Frame(step=k, t=k * self.h, positions=self.positions[k], target=self.target,
                          edges=self.edges_at(k), numbers=numbers.get(k, {}))
            if tr is not None:
                j = min(k // tr["every"], len(tr["truth"]) - 1)
                frame.t = k * tr["dt"] / tr["every"]
                frame.target, frame.estimate = tr["truth"][j], tr["estimate"][j]
                frame.covariance = tr["P"][j] if j < len(tr["P"]) else None
            yield frame
