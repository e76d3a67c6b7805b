"""The results folder while a run goes: ``timeseries.csv`` as steps complete, ``status.json``.

The monitor writes, as steps complete (at most every :data:`LIVE_PERIOD_S`, appended and
flushed each time):

- ``timeseries.csv``: one row per complete step, the columns of the final file
  (:func:`agents.results.summary.timeseries_rows`); the ``baseline_optimality_error``
  cells stay empty until the end, when the whole file is written again with them;
- ``status.json``: ``{"status": "running", "steps_complete": k, "pid": monitor pid,
  "updated_at": Unix time}``, replaced atomically each time.

At the end :func:`agents.results.folder.write_results` replaces both (``status.json``
then holds the run's final status). A folder whose ``status.json`` still says "running"
while its monitor (``pid``) is gone was cut off (the monitor was killed): every step in
its ``timeseries.csv`` is complete and exact.
"""

import csv
import json
import os
import time
from pathlib import Path

import numpy as np

from agents.results.atomic import write_atomic
from agents.results.runresult import RunResult
from agents.results.summary import TIMESERIES_HEADER, consensus_errors, timeseries_rows
from consensus.faults.runs import fault_history
from consensus.problem.law import history_from_positions

__all__ = ["LIVE_PERIOD_S", "LiveFolder", "write_status"]

LIVE_PERIOD_S = 0.5


def write_status(out, status, steps_complete, *, pid=None, reason=""):
    """Replace ``status.json`` in ``out`` atomically (``pid``: the process writing it live)."""
    body = {"status": status, "steps_complete": int(steps_complete), "reason": reason,
            "pid": pid, "updated_at": time.time()}
    write_atomic(Path(out) / "status.json", json.dumps(body, indent=2) + "\n")


class LiveFolder:
    """Append the complete steps of a run to ``timeseries.csv`` as they come.

    Parameters
    ----------
    out : str or Path
        The results folder (created if missing).
    scenario : scenarios.Scenario
    collector : agents.monitor.collector.Collector
    """

    def __init__(self, out, scenario, collector):
        self.out, self.scenario, self.collector = Path(out), scenario, collector
        self.out.mkdir(parents=True, exist_ok=True)
        self.law = scenario.law()
        self.written = -1
        #: The bytes sent by the end of step ``written``.
        self._bytes_total = 0
        self._last = 0.0
        self._fh = open(self.out / "timeseries.csv", "w", newline="")
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow(TIMESERIES_HEADER + ["bytes"] + (["n_alive"] if collector.survivors_only else []))
        self._fh.flush()
        write_status(self.out, "running", -1, pid=os.getpid())

    def update(self, *, force=False):
        """Append the steps completed since the last call (at most every LIVE_PERIOD_S unless forced)."""
        now = time.monotonic()
        upto = self.collector.complete
        if upto <= self.written or (not force and now - self._last < LIVE_PERIOD_S):
            return
        self._last = now
        first = self.written + 1
        history = self._slice(first, upto)
        history.bytes_sent = self._bytes(first, upto)  # the final file's column
        _, rows = timeseries_rows(RunResult(self.scenario, "processes", history, None),
                                  consensus=consensus_errors(history, self.law))
        for k, row in enumerate(rows):
            row[0] = first + k
        self._csv.writerows(rows)  # None as an empty cell, a float as its repr (as the final file)
        self._fh.flush()
        self.written = upto
        write_status(self.out, "running", upto, pid=os.getpid())

    def _bytes(self, first, last):
        """Return the bytes sent by the end of each step ``first..last`` (``collector.traffic``'s, from
        the total at ``first - 1`` on: counts, so the same integers)."""
        if first == 0:
            out = self.collector.traffic(last + 1)[1]
        else:
            out = (self._bytes_total + np.cumsum(self.collector.traffic_growth(first - 1, last)[1][1:])).astype(np.int64)
        self._bytes_total = int(out[-1])
        return out

    def _slice(self, first, last):
        """Return the History of the complete steps ``first..last`` (measures per step)."""
        c = self.collector
        positions = c.positions[first:last + 1].copy()
        G_hat = None if c.all_to_all else c.G_hat[first:last + 1].copy()
        if not c.survivors_only:
            return history_from_positions(self.law, positions, G_hat)
        alive = c.alive_mask(last + 1)[first:]
        positions[~alive] = 0.0  # not used by the measures (over the sensors alive)
        return fault_history(self.law, positions, G_hat, alive)

    def close(self):
        """Close the file (what was appended stays)."""
        self._fh.close()
