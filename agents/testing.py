"""The pytest plugin of sensor-swarm: the ``swarm`` fixture and two assertions about a run.

Installed with the package (entry point ``pytest11``: ``sensor_swarm``), so any test may
take the fixture::

    from agents.testing import assert_consensus, assert_converged

    def test_the_ring_settles(swarm):
        run = swarm("swarm-uav-ugv-ring-3d", engine="vectorized", set={"control.steps": 300})
        assert_converged(run, tol=1e-6, within=150, baseline_ratio=1.2)
        assert_consensus(run, tol=1e-6)

The fixture's clean-up is :func:`swarm_descendants` and :func:`stop_processes`. Importing
this module costs nothing (no numpy, no zenoh): the fixture imports the runner
when a test calls it, and a pytest run that uses neither pays for neither.
"""

import itertools
import math
import os
import signal
import time

from agents.checks import check_number, check_whole
from agents.engines.forked import process_running

__all__ = ["assert_consensus", "assert_converged", "stop_processes", "swarm", "swarm_descendants"]

#: How long the fixture's teardown waits for a leftover process after SIGTERM, then SIGKILL.
TERM_GRACE_S = 2.0
#: What the command line of a swarm process holds: ``python -m agents.<module>`` (agents,
#: monitor, fork server and its agents, live view).
_SWARM_CMDLINE = b"\0-m\0agents."


def _head(run):
    """Return ``<scenario> on <engine> (<graph>, <estimator>, m = <rounds>)`` of a run."""
    summary = run.summary
    net = summary.get("network")
    where = "all_to_all" if net is None else f"{net['graph']}, {net['estimator']}, m = {net['rounds_per_step']}"
    return f"{summary['scenario']} on {summary['engine']} ({where})"


def _number(x):
    """Return ``x`` in the shortest ``e`` notation that reads back as ``x`` (``1e-06``)."""
    for digits in range(17):
        text = f"{x:.{digits}e}"
        if float(text) == x:
            return text
    return repr(x)


def _check_run(run):
    """Fail the assertion of a run that did not complete; refuse what is not a run."""
    __tracebackhide__ = True
    if not all(hasattr(run, a) for a in ("status", "reason", "summary", "steps_to", "baseline")):
        raise TypeError(f"run: expected an agents.Run (from agents.run or the swarm fixture), "
                        f"got {type(run).__name__}")
    if run.status != "completed":
        raise AssertionError(f"{_head(run)}: run {run.status} ({run.reason})")


def _baseline_clause(run, tol):
    reached = run.baseline.steps_to(tol)
    if reached is None:
        return f"the all-to-all baseline did not reach it in {max(len(run.baseline.optimality_error) - 1, 0)} steps"
    return f"the all-to-all baseline reached it at step {reached}"


def assert_converged(run, tol=1e-6, *, within=None, baseline_ratio=None):
    """Assert that the optimality error of ``run`` settles at or below ``tol``.

    Parameters
    ----------
    run : agents.Run
    tol : float
        The error that counts as converged; it must hold from some step to the end.
    within : int, optional
        The latest step from which it must hold.
    baseline_ratio : float, optional
        The run's settled step must be at most this many times the baseline's.

    Raises
    ------
    AssertionError
        Naming the scenario, engine, graph, estimator, rounds per step, the error and its
        step, the goal and the baseline's step; or the status and reason of a run that
        did not complete.
    """
    __tracebackhide__ = True  # pytest shows the failure at the test's line
    check_number(tol, "tol")
    if within is not None:
        check_whole(within, "within")
    if baseline_ratio is not None:
        check_number(baseline_ratio, "baseline_ratio")
    _check_run(run)
    settled, err, goal = run.steps_to(tol), run.optimality_error, _number(tol)
    baseline = _baseline_clause(run, tol)
    if settled is None:
        raise AssertionError(f"{_head(run)}: optimality error {err[-1]:.1e} after {run.summary['steps']} steps, "
                             f"goal {goal}; {baseline}")
    if within is not None and settled > within:
        raise AssertionError(f"{_head(run)}: optimality error {err[within]:.1e} at step {within}, goal {goal} "
                             f"from step {within} on (held from step {settled}); {baseline}")
    reached = run.baseline.steps_to(tol)
    if baseline_ratio is not None and (reached is None or settled > baseline_ratio * reached):
        raise AssertionError(f"{_head(run)}: optimality error at or below {goal} from step {settled}, "
                             f"goal {baseline_ratio:g} x the baseline's step; {baseline}")


def assert_consensus(run, tol=1e-6):
    """Assert that the final consensus error of ``run`` is at most ``tol``.

    An all-to-all run (no ``[network]``) has no estimates to agree on: every sensor uses
    G itself, and the assertion holds.

    Raises
    ------
    AssertionError
        As :func:`assert_converged`, with the final consensus error.
    """
    __tracebackhide__ = True
    check_number(tol, "tol")
    _check_run(run)
    if run.consensus_error is None:
        return
    final = float(run.consensus_error[-1]) if len(run.consensus_error) else math.nan
    if not final <= tol:
        raise AssertionError(f"{_head(run)}: consensus error {final:.1e} after {run.summary['steps']} steps, "
                             f"goal {_number(tol)}")


def _parents():
    """Return ``{pid: parent pid}`` of every process /proc shows (empty without /proc)."""
    out = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return out
    for entry in entries:
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    out[int(entry)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue  # gone meanwhile
    return out


def swarm_descendants(root=None):
    """Return the pids of the live swarm processes below ``root`` (default: this process).

    A swarm process runs ``python -m agents.<module>``: an agent, the monitor, the fork
    server and the agents it forked, the live view. Zombies are left out (their command
    line is empty).
    """
    parents = _parents()
    below, todo, found = {}, [os.getpid() if root is None else root], []
    for pid, parent in parents.items():
        below.setdefault(parent, []).append(pid)
    while todo:
        for pid in below.get(todo.pop(), ()):
            todo.append(pid)
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    if _SWARM_CMDLINE in fh.read():
                        found.append(pid)
            except OSError:
                continue
    return found


def stop_processes(pids, grace_s=TERM_GRACE_S):
    """SIGTERM ``pids``, SIGKILL those still there after ``grace_s``; reap this process's children."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in pids:
            try:
                os.kill(pid, sig)
            except (ProcessLookupError, PermissionError):
                pass
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and _reap(pids):
            time.sleep(0.05)
        pids = _reap(pids)
        if not pids:
            return


def _reap(pids):
    """Return the pids still running (reaping those that are this process's ended children)."""
    alive = []
    for pid in pids:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:  # not our child (a grandchild), or reaped already
            pass
        if process_running(pid):
            alive.append(pid)
    return alive


try:
    import pytest
except ImportError:  # the assertions serve without pytest; the fixture needs it
    pytest = None

if pytest is not None:
    @pytest.fixture
    def swarm(tmp_path):
        """Return ``swarm(scenario, engine="reference", set=None)``, which runs a scenario.

        Each call returns the :class:`agents.Run` of :func:`agents.run` and writes its
        results folder under the test's ``tmp_path`` (``swarm-0``, ``swarm-1``, ...). After
        the test, passed, failed or interrupted, any swarm process it left is stopped.
        """
        before = set(swarm_descendants())
        count = itertools.count()

        def start(scenario, engine="reference", set=None):  # noqa: A002 - the name of --set
            from agents.api import run

            return run(scenario, engine=engine, set=set, out=tmp_path / f"swarm-{next(count)}")

        try:
            yield start
        finally:
            stop_processes([pid for pid in swarm_descendants() if pid not in before])
