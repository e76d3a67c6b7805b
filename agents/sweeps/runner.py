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

__all__ = ["run_sweep"]


def run_sweep(scenario_ref, varied, *, engine, out, jobs=None, scheduler=None, overrides=(), quiet=False):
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
    """
    out = Path(out).resolve()
    if os.path.exists(scenario_ref):
        scenario_ref = os.path.abspath(scenario_ref)
    keys = [k for k, _ in varied]
    check_command(out, {"scenario": scenario_ref, "vary": [[k, v] for k, v in varied],
                        "set": list(overrides), "engine": engine})
    combos = combinations(varied)
    rows = read_rows(out, keys)
    todo = [c for c in combos if c.key not in rows]
    tasks = [(c.key, (scenario_ref, [*overrides, *c.overrides()], engine, str(out / "runs" / c.folder())))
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
