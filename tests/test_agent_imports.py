"""Agent processes stay lean: no heavy library is imported on their path."""

import subprocess
import sys

HEAVY = ("networkx", "scipy", "matplotlib", "filterpy")


def test_agent_modules_do_not_import_heavy_libraries():
    code = (
        "import sys, agents.agent.process, agents.agent.__main__; "
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def test_the_fork_server_and_the_monitors_start_do_not_import_heavy_libraries():
    # The fork server pre-imports every agent role and loads the scenario; the monitor builds
    # its fault watch (its graph, networkx, only at the first departure).
    code = (
        "import sys; from agents.engines import forkserver; forkserver._preload('swarm-uav-ugv-ring-3d'); "
        "import agents.monitor.run; from agents.monitor.faultwatch import FaultWatch; "
        "from agents.plan import plan_run; from scenarios import load_scenario; "
        "sc = load_scenario('swarm-uav-ugv-ring-3d'); FaultWatch(sc, plan_run(sc)); "
        f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""
