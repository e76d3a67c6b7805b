"""A results folder read back: its summary, scenario, time series and trajectory.

:func:`load_run` checks what a command needs and raises :class:`BadRunDir` with one line
naming the folder and what is wrong: not a folder, no ``summary.json`` (not a results
folder, or one still being written: the summary is written last), an unreadable file.
"""

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["BadRunDir", "RunFolder", "load_run"]


class BadRunDir(ValueError):
    """A RUN_DIR that is not a readable results folder (one line, names the folder)."""


@dataclass
class RunFolder:
    """What a results folder holds; ``timeseries`` and ``trajectory`` are loaded on demand."""

    path: Path
    summary: dict

    @property
    def name(self):
        """Return the folder's name (how tables and legends call the run)."""
        return self.path.resolve().name

    @property
    def status(self):
        """Return how the run ended (``completed``, ``failed``, ``interrupted``)."""
        return self.summary.get("status", "?")

    def timeseries(self):
        """Return ``{column: ndarray}`` of ``timeseries.csv`` (empty cells as NaN)."""
        path = self.path / "timeseries.csv"
        try:
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise BadRunDir(f"{self.path}: cannot read timeseries.csv ({exc.strerror})") from None
        if not rows:
            raise BadRunDir(f"{self.path}: timeseries.csv is empty")
        header, body = rows[0], rows[1:]
        try:
            cols = {h: np.array([float(r[k]) if r[k] != "" else np.nan for r in body], dtype=float)
                    for k, h in enumerate(header)}
        except (ValueError, IndexError):
            raise BadRunDir(f"{self.path}: timeseries.csv is not the table a run writes") from None
        return cols

    def trajectory(self):
        """Return ``{name: ndarray}`` of ``trajectory.npz``."""
        path = self.path / "trajectory.npz"
        try:
            with np.load(path) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise BadRunDir(f"{self.path}: cannot read trajectory.npz ({exc})") from None
        if "positions" not in arrays:
            arrays["positions"] = np.empty((0, self.summary.get("n") or 0, self.summary.get("dim") or 2))
        if arrays["positions"].ndim != 3:
            raise BadRunDir(f"{self.path}: trajectory.npz: positions is not an array (K+1, n, d)")
        return arrays

    def link_record(self):
        """Return the :class:`~consensus.network.link_record.LinkRecord` of a range run
        (``trajectory.npz``'s ``edge_pairs`` and ``edge_steps``), or None for fixed links."""
        from consensus.network.link_record import LinkRecord

        arrays = self.trajectory()
        if "edge_pairs" not in arrays or "edge_steps" not in arrays:
            return None
        pairs, steps = (np.asarray(arrays[k], dtype=np.int64).reshape(-1, 2) for k in ("edge_pairs", "edge_steps"))
        if len(pairs) != len(steps):
            raise BadRunDir(f"{self.path}: trajectory.npz: edge_pairs and edge_steps differ in length")
        records = int(steps[:, 1].max()) + 1 if len(steps) else len(arrays["positions"])
        return LinkRecord(pairs, steps, max(records, int(self.summary.get("steps") or 0) + 1))

    def scenario(self):
        """Return the :class:`scenarios.Scenario` the run ran (its ``scenario.toml``)."""
        from scenarios import ScenarioError, load_scenario

        path = self.path / "scenario.toml"
        if not path.is_file():
            raise BadRunDir(f"{self.path}: no scenario.toml")
        try:
            return load_scenario(str(path))
        except ScenarioError as exc:
            raise BadRunDir(f"{self.path}: scenario.toml: {exc}") from None

    def tracking_truth(self):
        """Return ``(truth, estimate)`` of a tracking run, each shape (T, d), from ``tracking.csv``; or None."""
        path = self.path / "tracking.csv"
        if not path.is_file():
            return None
        try:
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
            header = rows[0]
            idx = [k for k, h in enumerate(header) if h.startswith("true_")]
            est = [k for k, h in enumerate(header) if h in ("moving_x", "moving_y", "moving_z")]
            truth = np.array([[float(r[k]) for k in idx] for r in rows[1:]], dtype=float)
            estimate = np.array([[float(r[k]) if r[k] else np.nan for k in est] for r in rows[1:]], dtype=float)
        except (OSError, IndexError, ValueError):
            raise BadRunDir(f"{self.path}: tracking.csv is not the table a tracking run writes") from None
        return truth, estimate


def load_run(path):
    """Return the :class:`RunFolder` at ``path``, or raise :class:`BadRunDir`."""
    p = Path(path)
    if not p.exists():
        raise BadRunDir(f"{path}: no such folder")
    if not p.is_dir():
        raise BadRunDir(f"{path}: not a folder (give a results folder written by swarm run)")
    summary_path = p / "summary.json"
    if not summary_path.is_file():
        raise BadRunDir(f"{path}: no summary.json (not a results folder, or the run is still writing it)")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadRunDir(f"{path}: summary.json is not readable JSON ({exc})") from None
    if not isinstance(summary, dict) or "status" not in summary or "scenario" not in summary:
        raise BadRunDir(f"{path}: summary.json is not a run's summary (no status or scenario)")
    return RunFolder(p, summary)
