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
