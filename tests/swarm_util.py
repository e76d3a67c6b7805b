"""Helpers of the processes-engine tests: small scenarios, relative errors, CLI runs."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from scenarios import validate

def chi2_ppf(q, dof):
    """``scipy.stats.chi2.ppf(q, dof)``; scipy.stats (half a second to import) is imported on first use."""
    from scipy.stats import chi2

    return chi2.ppf(q, dof)


def bad_start(theta_deg, radius, omega, seed):
    """Return the ``--set`` list of a bad start (benchmarks/consensus_tracking_study.py's)."""
    rng = np.random.default_rng(100 + seed)
    th = np.radians(theta_deg)
    centre = np.array([radius + 22.9 * np.cos(th), 22.9 * np.sin(th)])
    positions = [[float(centre[0] + u), float(centre[1] + v), 10.0] for u, v in rng.uniform(-3.0, 3.0, (8, 2))]
    return [f"sensors.positions={positions}", f"target.position=[{radius}, 0.0, 0.0]", f"tracking.omega={omega}",
            f"seed={seed}", "network.rounds_per_step=3", "tracking.compare_stationary=false"]


def turns(first, second, ids=str):
    """Parameters for every pair of ``first`` x ``second``, the pairs outside the quick suite marked slow.

    The quick suite runs each of ``first`` once, the values of ``second`` taking turns (the
    i-th of ``first`` with the (i mod len(second))-th of ``second``); the whole suite runs all.
    """
    import pytest

    return [pytest.param(a, b, id=f"{a}-{ids(b)}", marks=() if i % len(second) == j else pytest.mark.slow)
            for i, a in enumerate(first) for j, b in enumerate(second)]


def require(available, reason):
    """Skip a test whose requirement is missing on a developer's machine; fail it in CI.

    In CI (``CI=true``, as ``.ci/run`` sets) a missing Chromium or missing network namespaces
    must not pass as a green run that never ran the test.
    """
    import pytest

    if available:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}; CI=true: this test must run in CI", pytrace=False)
    pytest.skip(reason)


#: What a loaded machine (2 cores, load 20+) may add to the bounds a run derives from its own
#: constants (timeouts, grace periods): interpreters starting and exiting, results written,
#: threads waiting for a core. Bounds in the process tests are the code's plus this.
LOAD_SLACK_S = 10.0

#: The load the timed bounds allow for: 20 runnable tasks on 2 cores, so a thread that wakes
#: may wait about ``LOAD / CORES`` scheduler periods for a core.
LOAD, CORES = 20, 2
#: Linux CFS's scheduling period with 8 or more runnable tasks (``sched_latency_ns``, 24 ms).
SCHED_PERIOD_S = 0.024
#: What the load adds to one hand-off between threads (a wake delivered by another thread).
HANDOFF_S = LOAD / CORES * SCHED_PERIOD_S


def load_allowance(handoffs):
    """Return what a loaded machine may add to a wait that passes through ``handoffs`` threads.

    Each hand-off may wait ``HANDOFF_S`` (0.24 s) for a core: ten whole scheduling periods,
    where a quiet machine takes microseconds.
    """
    return handoffs * HANDOFF_S

#: How much of a failed run's stderr an assertion message shows (its last characters).
STDERR_TAIL = 3000


def swarm_script():
    """Return the path of the installed ``swarm`` console script next to this interpreter.

    The one way the tests find it: every command-line test runs the real script.
    """
    here = Path(sys.executable).parent / "swarm"
    found = str(here) if here.exists() else shutil.which("swarm")
    if not found:
        raise RuntimeError("the `swarm` console script is not installed (pip install -e .)")
    return found


def make_scenario(name, positions, target, *, network=None, control=None, constraint=None, altitudes=None):
    """Return a validated scenario built from plain values (dim from the target)."""
    raw = {"name": name, "dim": len(target), "target": {"position": list(target)},
           "sensors": {"positions": [list(map(float, row)) for row in positions]},
           "control": dict(control or {})}
    if altitudes is not None:
        raw["sensors"]["altitudes"] = list(altitudes)
    if constraint is not None:
        raw["constraint"] = dict(constraint)
    if network is not None:
        raw["network"] = dict(network)
    return validate(raw)


def random_positions(n, dim, seed, scale=5.0):
    """Return n generic positions, none near the origin."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    s = rng.normal(size=(n, dim))
    return scale * (s / np.linalg.norm(s, axis=1, keepdims=True)) * rng.uniform(0.6, 1.0, size=(n, 1))


def rel_error(a, b):
    """Return max |a - b| / max |a| (0 when both are 0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    scale = np.max(np.abs(a))
    return float(np.max(np.abs(a - b)) / scale) if scale else float(np.max(np.abs(b)))


def free_port():
    """Return a free TCP port on 127.0.0.1 below 32768 (outside the ephemeral range)."""
    rng = np.random.default_rng()
    for _ in range(200):
        port = int(rng.integers(20000, 32000))
        with socket.socket() as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port below 32768")


def default_sigint():
    """A ``preexec_fn``: give the child the default SIGINT disposition.

    A shell that runs the suite in the background (``nohup .ci/run &``, any background job of
    a non-interactive shell) ignores SIGINT, and an ignored signal stays ignored across
    ``exec``: without this the test's Ctrl-C would never reach its child.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def swarm(*args, timeout=120, **kw):
    """Run the ``swarm`` command line in a fresh interpreter (SIGINT at its default); return the CompletedProcess."""
    kw.setdefault("preexec_fn", default_sigint)
    return subprocess.run([swarm_script(), *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def start_swarm(*args, **kw):
    """Start the ``swarm`` command line in its own session, SIGINT at its default; return the Popen."""
    kw.setdefault("preexec_fn", default_sigint)
    return subprocess.Popen([swarm_script(), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, **kw)


def stop_process(proc, grace_s=20.0):
    """End a process started by :func:`start_swarm` (a router...) and its group; return its exit code.

    Ctrl-C first (SIGINT: a router ends cleanly, code 0), then SIGTERM to its process group after
    ``grace_s``, then SIGKILL to the group after ``grace_s`` more: nothing is left behind.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        if proc.poll() is not None:
            break
        try:
            (proc.send_signal if sig == signal.SIGINT else lambda s: os.killpg(proc.pid, s))(sig)
            proc.wait(timeout=grace_s)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            pass
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return proc.wait()


def kill_groups(procs):
    """SIGKILL the process group of every process of ``procs`` still running, and reap each (a test's clean-up)."""
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def read_summary(folder):
    """Return the parsed summary.json of a results folder."""
    with open(os.path.join(folder, "summary.json")) as fh:
        return json.load(fh)


def explain(run=None, folder=None):
    """Return what it takes to diagnose a process run that went wrong, for an assertion message.

    Parameters
    ----------
    run : RunResult, subprocess.CompletedProcess or subprocess.Popen, optional
        A result of :func:`agents.engines.launcher.run_processes` (its status and reason,
        which name the children that failed), or a ``swarm`` command that has ended (its
        exit code and the tail of its stderr; a Popen's stderr is read here).
    folder : path, optional
        A results folder: the status and reason of its summary.json.
    """
    parts = []
    if hasattr(run, "status") and hasattr(run, "reason"):
        parts.append(f"run: status {run.status!r}, reason {run.reason!r}, timing {run.timing}")
    elif run is not None:
        err = run.stderr
        if hasattr(err, "read"):
            err = err.read() if run.poll() is not None else "(still running)"
        parts.append(f"exit code {run.returncode}; stderr: ...{(err or '')[-STDERR_TAIL:]}")
    if folder is not None:
        try:
            s = read_summary(folder)
            parts.append(f"summary.json: status {s.get('status')!r}, reason {s.get('reason')!r}, "
                         f"steps {s.get('steps')}, timing {s.get('timing')}")
        except (OSError, ValueError) as exc:
            parts.append(f"summary.json: none ({exc})")
    return "\n".join(parts) or "(nothing to explain)"


def completed(result, engine="processes"):
    """Return ``result`` after asserting that it completed on ``engine`` (explained if not)."""
    assert result.status == "completed", explain(result)
    assert result.engine == engine
    return result


def write_scenario(scenario, folder):
    """Write a resolved scenario as TOML into ``folder``; return its path."""
    from scenarios import dump_toml

    path = os.path.join(folder, f"{scenario.name}.toml")
    with open(path, "w") as fh:
        fh.write(dump_toml(scenario.resolved))
    return path


def assert_refused(scenario, overrides, key, out, capsys):
    """Assert that ``overrides`` make ``scenario`` a ScenarioError naming ``key``, and ``swarm run``
    of them exit 2 with one line ``swarm: error: <key>: ...``."""
    import pytest

    from agents.cli import main
    from scenarios import ScenarioError, load_scenario

    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario, overrides)
    assert str(info.value).split(":")[0] == key, str(info.value)
    args = [f"--set={o}" for o in overrides]
    assert main(["run", scenario, *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1 and err[0].startswith(f"swarm: error: {key}:"), err

