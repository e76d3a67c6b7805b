"""The pytest plugin ``agents.testing``: found through its entry point, light, its fixture and its messages."""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

import agents
from agents.testing import assert_consensus, assert_converged, stop_processes, swarm_descendants
from swarm_util import default_sigint
from test_doctests import API_SECTION, readme_section

RING = "swarm-uav-ugv-ring-3d"
SLOW_RING = {"control.steps": 150, "network.rounds_per_step": 1}   # 150 steps are too few at m = 1
HEAVY = ("numpy", "zenoh", "scipy", "matplotlib", "networkx", "scenarios", "consensus")

FAILING_TEST = f'''
from agents.testing import assert_converged


def test_a_ring_that_cannot_settle(swarm):
    assert_converged(swarm("{RING}", engine="vectorized", set={SLOW_RING!r}))
'''

INTERRUPTED_TEST = f'''
def test_a_long_processes_run(swarm):
    swarm("{RING}", engine="processes", set={{"control.steps": 1000000}})
'''


def _children(pid):
    """Return the pids of the live (not zombie) children of ``pid``, read from /proc."""
    out = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[1] == str(pid) and fields[0] != "Z":
            out.append(int(entry))
    return out


def _user_pytest(folder, files, *args, **popen):
    """Write ``files`` into an empty ``folder`` and start ``python -m pytest`` there, as a user would."""
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTEST_ADDOPTS", "PYTEST_DISABLE_PLUGIN_AUTOLOAD",
                                                            "PYTEST_PLUGINS", "PYTHONPATH")}
    return subprocess.Popen([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", *args], cwd=folder,
                            env=dict(env, MPLBACKEND="Agg"), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, preexec_fn=default_sigint, **popen)


def _finish(proc, timeout=120):
    out, _ = proc.communicate(timeout=timeout)
    return proc.returncode, out


def _readme_user_test():
    section, _ = readme_section(API_SECTION)
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    user = [b for b in blocks if "def test_" in b]
    assert len(user) == 1 and len(user[0].splitlines()) <= 10
    return user[0]


@pytest.mark.slow
def test_a_user_test_file_passes_and_a_failing_check_prints_its_message(tmp_path):
    procs = {"user": _user_pytest(tmp_path / "user", {"test_user.py": _readme_user_test()}),
             "failing": _user_pytest(tmp_path / "failing", {"test_check.py": FAILING_TEST})}
    with ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip(procs, pool.map(_finish, procs.values())))
    code, out = done["user"]
    assert code == 0 and "1 passed" in out, out
    run = agents.run(RING, engine="vectorized", set=SLOW_RING)
    expected = (f"{RING} on vectorized (cycle, flow, m = 1): optimality error "
                f"{run.optimality_error[-1]:.1e} after {run.summary['steps']} steps, goal 1e-06; "
                f"the all-to-all baseline reached it at step {run.baseline.steps_to(1e-6)}")
    assert run.steps_to(1e-6) is None and run.baseline.steps_to(1e-6) is not None
    code, out = done["failing"]
    assert code == 1 and "1 failed" in out, out
    assert re.search(rf"^E +AssertionError: {re.escape(expected)}$", out, flags=re.M), out
    with pytest.raises(AssertionError) as caught:
        assert_converged(run)
    assert str(caught.value) == expected


def test_the_plugin_imports_nothing_heavy():
    code = f"import sys, agents.testing; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def test_a_processes_run_of_the_fixture_leaves_no_child(swarm, tmp_path):
    before = set(_children(os.getpid()))
    run = swarm(RING, engine="processes", set={"control.steps": 20})
    assert run.ok, run.reason
    assert run.folder == tmp_path / "swarm-0" and (run.folder / "summary.json").exists()
    assert run.summary["engine"] == "processes" and run.summary["steps"] == 20
    assert set(_children(os.getpid())) - before == set()
    assert swarm_descendants() == []


def test_the_teardown_stops_a_swarm_process_left_behind():
    stray = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "-m", "agents.stray"])
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        deadline = time.monotonic() + 10
        while stray.pid not in swarm_descendants() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert swarm_descendants() == [stray.pid]
        stop_processes(swarm_descendants())
        assert not os.path.exists(f"/proc/{stray.pid}") and other.poll() is None
    finally:
        for proc in (stray, other):
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_an_interrupted_test_leaves_no_process(tmp_path):
    proc = _user_pytest(tmp_path / "user", {"test_long.py": INTERRUPTED_TEST}, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while len(swarm_descendants(proc.pid)) < 3 and time.monotonic() < deadline:
            time.sleep(0.1)
        started = swarm_descendants(proc.pid)
        assert len(started) >= 3, "the run never started its processes"
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGINT)
        code, out = _finish(proc, timeout=60)
    finally:
        proc.kill()
    assert code == 2 and "KeyboardInterrupt" in out, out
    assert [pid for pid in started if os.path.exists(f"/proc/{pid}")] == [], out


def test_the_assertions_name_what_failed():
    ring = agents.run(RING, engine="vectorized", set={"control.steps": 150})
    settled, base = ring.steps_to(1e-6), ring.baseline.steps_to(1e-6)
    head = f"{RING} on vectorized (cycle, flow, m = 4)"
    assert_converged(ring, within=settled, baseline_ratio=settled / base)
    with pytest.raises(AssertionError) as caught:
        assert_converged(ring, within=settled - 1)
    assert str(caught.value) == (f"{head}: optimality error {ring.optimality_error[settled - 1]:.1e} at step "
                                 f"{settled - 1}, goal 1e-06 from step {settled - 1} on (held from step {settled}); "
                                 f"the all-to-all baseline reached it at step {base}")
    with pytest.raises(AssertionError) as caught:
        assert_converged(ring, baseline_ratio=1.0)
    assert str(caught.value) == (f"{head}: optimality error at or below 1e-06 from step {settled}, "
                                 f"goal 1 x the baseline's step; the all-to-all baseline reached it at step {base}")
    assert_consensus(ring, tol=float(ring.consensus_error[-1]))
    with pytest.raises(AssertionError) as caught:
        assert_consensus(ring, tol=2.5e-9)
    assert str(caught.value) == f"{head}: consensus error {ring.consensus_error[-1]:.1e} after 150 steps, goal 2.5e-09"


def test_an_all_to_all_run_and_a_failed_run_in_the_messages():
    short = agents.run("fig4b-ellipse-2d-n3", set={"control.steps": 50})
    assert_consensus(short)
    with pytest.raises(AssertionError) as caught:
        assert_converged(short)
    assert str(caught.value) == (f"fig4b-ellipse-2d-n3 on reference (all_to_all): optimality error "
                                 f"{short.optimality_error[-1]:.1e} after 50 steps, goal 1e-06; "
                                 "the all-to-all baseline did not reach it in 50 steps")
    failed = agents.run("fig4b-ellipse-2d-n3", set={"control.step": 50, "control.steps": 40, "network.graph": "cycle"})
    for check in (assert_converged, assert_consensus):
        with pytest.raises(AssertionError) as caught:
            check(failed)
        assert str(caught.value) == (f"fig4b-ellipse-2d-n3 on reference (cycle, flow, m = 1): "
                                     f"run failed ({failed.reason})")
    with pytest.raises(TypeError, match="run: expected an agents.Run"):
        assert_converged(short.summary)
    with pytest.raises(ValueError, match="within: expected a whole number >= 0"):
        assert_converged(short, within=-1)
