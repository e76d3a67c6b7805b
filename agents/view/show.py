"""``swarm show RUN_DIR``: a finished run's summary, as ``swarm run`` prints it at its end.

With ``--json`` the raw ``summary.json`` instead. The exit code is the run's own: 0
completed, 1 failed, 130 interrupted (so ``swarm show DIR && ...`` tests the run).
"""

import json
import sys

from agents.view.folder import load_run

__all__ = ["EXIT_BY_STATUS", "show"]

#: The exit code of ``swarm run`` for each status (and so of ``swarm show``).
EXIT_BY_STATUS = {"completed": 0, "failed": 1, "interrupted": 130}


def show(run_dir, *, as_json=False, file=None):
    """Print the summary of the results folder ``run_dir``; return the run's exit code.

    Raises
    ------
    agents.view.folder.BadRunDir
        If ``run_dir`` is not a readable results folder.
    """
    from agents.results.console import format_summary

    run = load_run(run_dir)
    file = file or sys.stdout
    if as_json:
        print(json.dumps(run.summary, indent=2), file=file)
    else:
        try:
            text = format_summary(run.summary, run.path)
        except (KeyError, TypeError, ValueError) as exc:
            from agents.view.folder import BadRunDir

            raise BadRunDir(f"{run_dir}: summary.json lacks what a run's summary has ({exc!r})") from None
        print(text, file=file)
    return EXIT_BY_STATUS.get(run.status, 1)
