"""The Python face of ``swarm run`` and ``swarm sweep``: :func:`run` and :func:`sweep`.

Both go through the code of the commands: the scenario loader and its validation, the
engines' :func:`~agents.engines.select.run_scenario`, the writers of the results folder
and of ``sweep.csv``. Nothing heavy is imported before a call needs it.
"""

import csv
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from agents.checks import check_whole

__all__ = ["run", "sweep"]


def _check_engine(engine):
    from agents.engines.select import ENGINES

    if engine not in ENGINES:
        raise ValueError(f"engine: {engine!r} is not an engine (expected one of: {', '.join(ENGINES)})")


def run(scenario, *, engine="reference", set=None, out=None, plots=False, quiet=True):  # noqa: A002
    """Run a scenario as ``swarm run`` does; return its :class:`~agents.outcome.Run`.

    Parameters
    ----------
    scenario : str, os.PathLike, dict or scenarios.Scenario
        A shipped name, a path to a ``.toml`` file, a dict of the scenario's tables, or a
        scenario already loaded.
    engine : str
        ``"reference"``, ``"vectorized"`` or ``"processes"``.
    set : dict, optional
        Dotted keys to values, like ``--set``: a ``str`` is the text after ``=``, other
        values are written as TOML, ``None`` removes the key.
    out : str or os.PathLike, optional
        The results folder to write (created if missing), as ``swarm run --out DIR --force``
        writes it; None writes none.
    plots : bool
        Draw the PNG plots in ``out``.
    quiet : bool
        No progress bar (the processes engine's, on a terminal).

    Returns
    -------
    agents.outcome.Run
        Also for a run that failed (``status`` "failed", ``reason`` why).

    Raises
    ------
    scenarios.ScenarioError
        For a bad scenario or ``set``, with the line ``swarm run`` prints after ``swarm: error:``.
    ValueError, TypeError
        For an unknown ``engine``, ``plots`` without ``out``, an ``out`` that cannot be a
        folder, arguments of another type.
    KeyboardInterrupt
        After Ctrl-C: the engine has stopped its processes and the folder (if any) is written.
    """
    from agents.engines.select import check_engine, run_scenario
    from agents.outcome import Run
    from agents.results.folder import write_folder
    from agents.results.summary import build_summary, consensus_errors
    from agents.sources import resolve

    _check_engine(engine)
    if plots and out is None:
        raise ValueError("plots: the plots are drawn in the results folder; give out as well")
    sc = resolve(scenario, set)
    check_engine(sc, engine)  # what the engine refuses, before a folder is made
    folder = None if out is None else Path(out)
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"out: {folder}: cannot make the results folder ({exc.strerror})") from None
    result = run_scenario(sc, engine, quiet=quiet, out=None if folder is None else str(folder))
    consensus = consensus_errors(result.swarm, sc.law())
    if folder is None:
        summary = build_summary(result, consensus=consensus)
    else:
        summary = write_folder(result, folder, plots=plots)
    outcome = Run(result, summary=summary, consensus_error=consensus, folder=folder)
    if outcome.status == "interrupted":
        raise KeyboardInterrupt(f"{sc.name}: {outcome.reason}")
    return outcome


def _varied(vary):
    """Return ``vary`` as ``run_sweep`` takes it: ``[(key, [value text, ...]), ...]``."""
    from agents.sources import override_text
    from agents.sweeps.grid import NONE

    if not isinstance(vary, Mapping) or not vary:
        raise TypeError("vary: expected a non-empty mapping of dotted keys to lists of values")
    varied = []
    for key, values in vary.items():
        if not isinstance(key, str) or "=" in key or not key.strip():
            raise ValueError(f"vary: {key!r} is not a dotted key such as 'network.graph'")
        if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
            raise TypeError(f"vary[{key!r}]: expected a list of values, got {type(values).__name__}")
        values = list(values)
        if not values:
            raise ValueError(f"vary[{key!r}]: expected a non-empty list of values")
        # None removes the key for its row, as the value none of --vary does
        varied.append((key, [NONE if v is None else override_text(key, v).partition("=")[2] for v in values]))
    return varied


def sweep(scenario, vary, *, engine="vectorized", jobs=1, out=None, set=None, drop_foreign=False):  # noqa: A002
    """Run ``scenario`` over every combination of ``vary`` as ``swarm sweep`` does; return its rows.

    Parameters
    ----------
    scenario : str, os.PathLike, dict or scenarios.Scenario
        As for :func:`run`.
    vary : dict
        Dotted key -> list of values (each as a ``set`` value; None removes the key for
        that row); the runs are the Cartesian product, the first key varying slowest.
    engine : str
    jobs : int
        Worker processes.
    out : str or os.PathLike, optional
        The sweep's folder (``sweep.csv``, ``runs/``); a rerun resumes it. None: a
        temporary folder, removed afterwards (the rows' ``run`` is then "").
    set : dict, optional
        Overrides of every run, as for :func:`run`.
    drop_foreign : bool
        Drop, row by row, the keys of another choice of a varied key (``--drop-foreign``);
        without it such rows are refused before any run.

    Returns
    -------
    list of dict
        The rows of ``sweep.csv`` in the order of the combinations: the varied keys, then
        ``status, reason, n, steps, steps_to_1e-6, ...``, every cell the text the file holds.

    Raises
    ------
    scenarios.ScenarioError
        For a bad scenario, ``set`` or ``vary`` value (the sweep's own scenario is checked first),
        or rows with keys of another choice (without ``drop_foreign``).
    """
    from agents.sources import resolve

    _check_engine(engine)
    check_whole(jobs, "jobs", low=1)
    varied = _varied(vary)
    resolve(scenario, set)  # the sweep's own scenario must be valid
    if out is not None:
        return _sweep_into(Path(out), scenario, set, varied, engine, jobs, drop_foreign)
    with tempfile.TemporaryDirectory(prefix="swarm-sweep-") as tmp:
        rows = _sweep_into(Path(tmp) / "sweep", scenario, set, varied, engine, jobs, drop_foreign)
        return [dict(row, run="") for row in rows]


def _sweep_into(out, scenario, overrides, varied, engine, jobs, drop_foreign):
    """Run the sweep into ``out``; return the rows of its ``sweep.csv``."""
    from agents.sources import sweep_source
    from agents.sweeps.runner import run_sweep

    ref, texts = sweep_source(scenario, overrides, out)
    run_sweep(ref, varied, engine=engine, out=out, jobs=jobs, overrides=texts, quiet=True,
              drop_foreign=drop_foreign)
    with open(os.path.join(out, "sweep.csv"), newline="") as fh:
        return list(csv.DictReader(fh))
