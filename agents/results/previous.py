"""What a results folder already holds: the previous run's scenario and files.

``swarm run --out DIR`` writes into an existing folder only when it is empty or holds a
previous result of the same scenario (or with ``--force``); :func:`remove_stale` removes
the previous run's files that the new run did not write, once it is written.
"""

import json
import os
from pathlib import Path

__all__ = ["previous_files", "previous_scenario", "remove_stale"]

#: Folders of a previous run removed with its files (the agents' logs of a failed run).
RESULT_FOLDERS = ("logs",)


def _summary(folder):
    try:
        with open(os.path.join(folder, "summary.json")) as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def previous_scenario(folder):
    """Return the scenario name of the result in ``folder``, or None when it holds none."""
    data = _summary(folder)
    name = None if data is None else data.get("scenario")
    return name if isinstance(name, str) else None


def previous_files(folder):
    """Return the files the previous result in ``folder`` listed (empty when none)."""
    data = _summary(folder)
    files = [] if data is None else data.get("files") or []
    return [f for f in files if isinstance(f, str) and "/" not in f and f not in ("", ".", "..")]


def remove_stale(folder, old_files, new_files):
    """Remove the previous run's files (``old_files``) that the new run did not write, and its logs."""
    folder = Path(folder)
    for name in set(old_files) - set(new_files):
        (folder / name).unlink(missing_ok=True)
    for sub in RESULT_FOLDERS:
        if not (folder / sub).is_dir():
            continue
        for path in (folder / sub).iterdir():
            if f"{sub}/{path.name}" not in new_files and path.is_file():
                path.unlink()
        if not any((folder / sub).iterdir()):
            (folder / sub).rmdir()
