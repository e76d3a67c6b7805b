"""Helpers of the processes-engine tests: small scenarios, relative errors, CLI runs."""

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from scenarios import validate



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


def swarm(*args, timeout=120, **kw):
    """Run the ``swarm`` command line in a fresh interpreter; return the CompletedProcess."""
    return subprocess.run([swarm_script(), *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def start_swarm(*args, **kw):
    """Start the ``swarm`` command line in its own session; return the Popen."""
    return subprocess.Popen([swarm_script(), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, **kw)


def read_summary(folder):
    """Return the parsed summary.json of a results folder."""
    with open(os.path.join(folder, "summary.json")) as fh:
        return json.load(fh)


def write_scenario(scenario, folder):
    """Write a resolved scenario as TOML into ``folder``; return its path."""
    from scenarios import dump_toml

    path = os.path.join(folder, f"{scenario.name}.toml")
    with open(path, "w") as fh:
        fh.write(dump_toml(scenario.resolved))
    return path
