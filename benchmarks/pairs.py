"""Interleaved pairs of ``swarm run``: the same run without and with a flag, so ratios survive load.

Used by ``view_overhead.py`` and ``foxglove_overhead.py``: :func:`overhead_scenarios` gives the
two scenarios both measure (the default swarm scenario and a cycle of 20), :func:`interleave`
runs the pairs.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from engine import scenario_toml  # noqa: E402

#: The command line of ``swarm`` in this interpreter.
SWARM = [sys.executable, "-m", "agents.cli"]


def overhead_scenarios(tmp, cycle_steps):
    """Return ``[(label, scenario)]``: the default swarm scenario and a cycle of 20 written into ``tmp``."""
    cycle = os.path.join(tmp, "cycle-20.toml")
    with open(cycle, "w") as fh:
        fh.write(scenario_toml("cycle", 20, steps=cycle_steps))
    return [("swarm-uav-ugv-ring-3d (default)", "swarm-uav-ugv-ring-3d"), ("cycle of 20", cycle)]


def interleave(label, scenario, repeat, run_once, flag, names=("plain", "with")):
    """Return ``repeat`` pairs of ``run_once(scenario, out, on)`` and their medians of rounds/s.

    The result: ``pairs`` (each ``{names[0]: figures, names[1]: figures}``), ``median_without``,
    ``median_with`` and ``median_ratio`` (of the per-pair ratios with / without). Every other
    pair runs the flag first, so that a load that rises (or falls) through the measurement
    does not favour either side.
    """
    import statistics
    import tempfile

    pairs = []
    with tempfile.TemporaryDirectory(prefix="swarm-bench-pairs-") as tmp:
        for r in range(repeat):
            pair = {}
            order = list(zip((False, True), names))
            for on, name in (order if r % 2 == 0 else order[::-1]):
                pair[name] = run_once(scenario, os.path.join(tmp, f"{r}-{name}"), on)
                print(f"{label} #{r + 1} {'with' if on else 'without'} {flag}: "
                      f"{pair[name]['rounds_per_s']:.0f} rounds/s", file=sys.stderr)
            pairs.append(pair)
    off, on = ([p[name]["rounds_per_s"] for p in pairs] for name in names)
    return {"scenario": label, "pairs": pairs, "median_without": statistics.median(off),
            "median_with": statistics.median(on), "median_ratio": statistics.median(b / a for a, b in zip(off, on))}


def parse_args(doc, argv, repeat=3):
    """Return the arguments both scripts take: ``--repeat`` (default ``repeat``), ``--cycle-steps``, ``--json``."""
    import argparse

    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=repeat)
    parser.add_argument("--cycle-steps", type=int, default=1500, help="steps of the cycle of 20 (m = 1)")
    parser.add_argument("--json", metavar="PATH")
    return parser.parse_args(argv)


def save(results, path):
    """Write ``results`` as JSON to ``path`` (nothing when None)."""
    import json

    if path:
        with open(path, "w") as fh:
            json.dump(results, fh, indent=2)


def run_with_client(args, out, url_pattern=None, client=None, counts=None, timeout_s=600):
    """Run ``swarm`` with ``args``; return the ``summary.json`` it wrote into ``out``.

    With ``url_pattern``, the first stderr line it matches gives the URL (group 1) of what the run
    serves, and ``client(url, stop, counts)`` reads it on a thread until the run has ended.
    """
    import json
    import re
    import signal
    import subprocess
    import threading

    proc = subprocess.Popen([*SWARM, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    stop = threading.Event()
    try:
        if url_pattern is not None:
            for line in proc.stderr:
                found = re.search(url_pattern, line)
                if found:
                    break
            else:
                raise RuntimeError(f"no URL matching {url_pattern} on stderr")
            threading.Thread(target=client, args=(found.group(1), stop, counts), daemon=True).start()
        err = proc.stderr.read()
        if proc.wait(timeout_s) != 0:
            raise RuntimeError(f"swarm run exited {proc.returncode}: {err[-500:]}")
    finally:
        stop.set()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    with open(os.path.join(out, "summary.json")) as fh:
        return json.load(fh)


def measure_all(args, measure):
    """Return ``measure(label, scenario, args.repeat)`` of each of :func:`overhead_scenarios`."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="swarm-bench-scenarios-") as tmp:
        return [measure(label, scenario, args.repeat) for label, scenario in overhead_scenarios(tmp, args.cycle_steps)]
