"""Run a sweep: every combination not yet done, on local worker processes or a Dask cluster.

Local workers are fresh interpreters (``spawn``: a worker may open Zenoh sessions, and
nothing is ever forked after that); each runs one combination at a time. What a worker
runs lives in :mod:`agents.sweeps.worker`, so that a worker imports neither this module
nor the figures' matplotlib. ``sweep.csv`` is
rewritten as each row completes, so a sweep that is killed halfway resumes where it was.
"""

import multiprocessing
import os
import sys
from pathlib import Path

from agents.engines.progress import ProgressBar
from agents.sweeps.grid import combinations
from agents.sweeps.plots import draw_sweep
from agents.sweeps.table import check_command, read_rows, write_rows
from agents.sweeps.worker import init_worker, run_combination, run_task
from scenarios import ScenarioError, validate
from scenarios.foreign import drop_foreign as drop_foreign_keys, foreign_keys
from scenarios.loader import edited_table, read_scenario

__all__ = ["base_scenario", "run_sweep"]


def base_scenario(scenario_ref, overrides=(), unset=(), drop_foreign=False):
    """Return the sweep's own validated scenario (its ``--set``, ``--unset`` and ``--drop-foreign`` applied).

    Raises
    ------
    ScenarioError
        For an ``--unset`` key the scenario does not have, or an invalid scenario.
    """
    raw = edited_table(scenario_ref, overrides, unset, strict=True)
    if drop_foreign:
        drop_foreign_keys(raw)
    return validate(raw)


def _row_unset(combo, unset):
    """Return the keys a row removes: ``--unset`` ones the row does not set, then its ``none`` values."""
    return [k for k in unset if k not in combo.values] + combo.unset()


def _check_foreign(scenario_ref, combos, overrides, unset):
    """Refuse, before any run, the rows that hold a key of another choice (every one, one line each)."""
    read_scenario(scenario_ref)  # a scenario that cannot be read: its own message, once
    lines = []
    for c in combos:
        raw = edited_table(scenario_ref, [*overrides, *c.overrides()], _row_unset(c, unset))
        lines += [f"{message}, in row {c.index} ({c.label()}); --drop-foreign drops it for such rows"
                  for _, message in foreign_keys(raw)]
    if lines:
        raise ScenarioError(lines)


def run_sweep(scenario_ref, varied, *, engine, out, jobs=None, scheduler=None, overrides=(), quiet=False,
              unset=(), drop_foreign=False, plots=True):
    """Run every combination of ``varied`` not yet in ``out/sweep.csv``; return ``{status: count}``.

    Parameters
    ----------
    scenario_ref : str
        A scenario path or shipped name.
    varied : list of (str, list of str)
        From :func:`agents.sweeps.grid.parse_vary`.
    engine : str
    out : str or Path
    jobs : int, optional
        Local worker processes (default: the cores).
    scheduler : str, optional
        Address of a Dask distributed scheduler: the runs go to its workers instead.
    overrides : sequence of str
        ``KEY=VALUE`` overrides for every combination (``--set``).
    quiet : bool
        No progress bar.
    unset : sequence of str
        Keys removed from every combination that does not set them (``--unset``).
    drop_foreign : bool
        Drop, row by row, the keys of another choice of a choosing key (``--drop-foreign``);
        without it such keys are refused before any run, every one in one error.
    plots : bool
        Draw the sweep's figures (``--no-plots``: not).

    Raises
    ------
    ScenarioError
        For rows with keys of another choice (without ``drop_foreign``), or a folder of another sweep.
    """
    out = Path(out).resolve()
    if os.path.exists(scenario_ref):
        scenario_ref = os.path.abspath(scenario_ref)
    keys = [k for k, _ in varied]
    combos = combinations(varied)
    if not drop_foreign:
        _check_foreign(scenario_ref, combos, overrides, unset)
    command = {"scenario": scenario_ref, "vary": [[k, v] for k, v in varied], "set": list(overrides),
               "engine": engine}
    command.update({"unset": list(unset)} if unset else {}, **({"drop_foreign": True} if drop_foreign else {}))
    check_command(out, command)
    rows = read_rows(out, keys)
    todo = [c for c in combos if c.key not in rows]
    tasks = [(c.key, (scenario_ref, [*overrides, *c.overrides()], engine, str(out / "runs" / c.folder()),
                      _row_unset(c, unset), drop_foreign))
             for c in todo]
    bar = ProgressBar(len(combos), enabled=not quiet and sys.stderr.isatty(), unit="runs")
    bar.update(len(rows))
    run = _on_dask if scheduler else _on_pool
    try:
        for key, row in run(tasks, jobs or os.cpu_count() or 1, scheduler):
            rows[key] = row
            write_rows(out, keys, [(c.key, rows[c.key]) for c in combos if c.key in rows])
            bar.update(len(rows))
    finally:
        bar.close()
    if plots:
        draw_sweep(out, keys, [(c.values, rows[c.key]) for c in combos if c.key in rows])
    counts = {}
    for row in rows.values():
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    return counts


def _on_pool(tasks, jobs, _scheduler):
    """Yield ``(key, row)`` as the local workers finish them."""
    if not tasks:
        return
    ctx = multiprocessing.get_context("spawn")
    pool = ctx.Pool(min(jobs, len(tasks)), initializer=init_worker)
    try:
        results = pool.imap_unordered(run_task, tasks)
        for _ in tasks:
            yield _next(results)
    except BaseException:
        pool.terminate()  # Ctrl-C: SIGTERM to the workers, whose engines remove their children
        pool.join()
        raise
    pool.close()  # every task done: the idle workers leave by themselves
    pool.join()


def _next(results, poll_s=0.25):
    """Return the next result, waking every ``poll_s`` so that Ctrl-C reaches this thread.

    A wait without a timeout may never see SIGINT (the kernel can hand the signal to one
    of the pool's threads), and the workers, each in its own session, do not get the
    terminal's Ctrl-C themselves.
    """
    while True:
        try:
            return results.next(timeout=poll_s)
        except multiprocessing.TimeoutError:
            continue


def _on_dask(tasks, _jobs, scheduler):
    """Yield ``(key, row)`` as the Dask cluster at ``scheduler`` finishes them."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--scheduler needs Dask distributed: pip install -e \".[cluster]\"") from None
    if not tasks:
        return
    with Client(scheduler, timeout="10s") as client:
        futures = {client.submit(run_combination, *args, pure=False): key for key, args in tasks}
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            client.cancel(list(futures))
