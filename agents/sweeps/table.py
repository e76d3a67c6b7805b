"""``sweep.csv``: one row per combination, rewritten whole as rows complete; read back to resume.

Next to it ``sweep.json`` records the command (scenario, varied keys, overrides, engine), so
that a rerun into the same folder resumes only the same sweep.
"""

import csv
import io
import json
from pathlib import Path

from agents.results.atomic import write_atomic
from agents.sweeps.worker import RESULT_COLUMNS
from scenarios import ScenarioError

__all__ = ["DONE", "check_command", "first_failure", "read_rows", "write_rows"]

#: Statuses of a row that a rerun keeps (an interrupted one is run again).
DONE = ("completed", "failed", "invalid")


def check_command(out, command):
    """Record the sweep's command in ``out/sweep.json``; refuse a folder that holds another sweep."""
    path = Path(out) / "sweep.json"
    if path.exists():
        try:
            previous = json.loads(path.read_text())
        except (OSError, ValueError):
            previous = None
        if previous != command:
            raise ScenarioError(f"--out {out}: holds a sweep of another command (see its sweep.json); "
                                "choose another folder")
        return
    Path(out).mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(command, indent=2) + "\n")


def read_rows(out, keys):
    """Return ``{combination key: row}`` of the finished rows of ``out/sweep.csv`` (empty if none).

    A row is finished when its status is in :data:`DONE` and, but for an ``invalid`` one, its
    run's folder holds a ``summary.json`` (a row whose run raised has none: it runs again).
    """
    path = Path(out) / "sweep.csv"
    if not path.exists():
        return {}
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {tuple(r[k] for k in keys): r for r in rows if r.get("status") in DONE
            and (r["status"] == "invalid" or (r.get("run") and (Path(r["run"]) / "summary.json").is_file()))}


def first_failure(out, keys):
    """Return ``"<row values>: <reason>"`` of the first invalid or failed row of ``out/sweep.csv`` (None if none)."""
    for values, row in read_rows(out, keys).items():
        if row["status"] in ("invalid", "failed"):
            return f"{', '.join(f'{k}={v}' for k, v in zip(keys, values))}: {row['status']}, {row['reason']}"
    return None


def write_rows(out, keys, rows):
    """Write ``out/sweep.csv``: one column per varied key, then :data:`RESULT_COLUMNS`.

    ``rows`` is a list of ``(values, row)`` in the order of the combinations.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([*keys, *RESULT_COLUMNS])
    for values, row in rows:
        writer.writerow([*values, *("" if row.get(c) is None else _cell(row[c]) for c in RESULT_COLUMNS)])
    write_atomic(Path(out) / "sweep.csv", buf.getvalue())


def _cell(value):
    return repr(value) if isinstance(value, float) else str(value)
