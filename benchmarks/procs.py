"""Process helpers shared by the benchmarks: memory from /proc, child process groups, machine.

Only the standard library, so the bare-loop worker can import it without slowing its start.
"""

import os
import platform
import signal
import subprocess
import sys
import time

__all__ = [
    "ChildGroup",
    "free_ports",
    "machine_info",
    "memory_of",
    "pids_matching",
]

MB = 1024.0 * 1024.0


def memory_of(pid="self"):
    """Return ``{rss_mb, hwm_mb, private_mb, pss_mb}`` of a process (None where unreadable).

    ``rss_mb`` and ``hwm_mb`` are VmRSS and VmHWM of ``/proc/<pid>/status``; ``private_mb`` is
    Private_Clean + Private_Dirty and ``pss_mb`` is Pss of ``/proc/<pid>/smaps_rollup``.
    """
    out = {"rss_mb": None, "hwm_mb": None, "private_mb": None, "pss_mb": None}
    status = _read_kb_fields(f"/proc/{pid}/status", ("VmRSS", "VmHWM"))
    rollup = _read_kb_fields(f"/proc/{pid}/smaps_rollup", ("Private_Clean", "Private_Dirty", "Pss"))
    if "VmRSS" in status:
        out["rss_mb"] = status["VmRSS"] / 1024.0
    if "VmHWM" in status:
        out["hwm_mb"] = status["VmHWM"] / 1024.0
    if "Private_Clean" in rollup and "Private_Dirty" in rollup:
        out["private_mb"] = (rollup["Private_Clean"] + rollup["Private_Dirty"]) / 1024.0
    if "Pss" in rollup:
        out["pss_mb"] = rollup["Pss"] / 1024.0
    return out


def _read_kb_fields(path, names):
    values = {}
    try:
        with open(path) as fh:
            for line in fh:
                key, _, rest = line.partition(":")
                if key in names:
                    values[key] = float(rest.split()[0])
    except (OSError, ValueError, IndexError):
        pass
    return values


def pids_matching(needles):
    """Return the pids whose command line contains any of the strings ``needles``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmdline = fh.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if any(needle in cmdline for needle in needles):
            found.append(int(entry))
    return found


def free_ports(count, *, low=20000, high=32000):
    """Return ``count`` distinct TCP ports of 127.0.0.1 that are free now, all below 32768.

    Ports below the ephemeral range cannot collide with an outgoing connection's source port.
    The scan starts at a random port of the range (and wraps around), so that two runs
    started at the same time rarely probe the same ports.
    """
    import random
    import socket

    start = random.Random(time.time_ns() ^ os.getpid()).randrange(low, high)
    ports = []
    for k in range(high - low):
        if len(ports) == count:
            break
        port = low + (start - low + k) % (high - low)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
        ports.append(port)
    if len(ports) < count:
        raise RuntimeError(f"only {len(ports)} free ports in {low}..{high}, need {count}")
    return ports


class ChildGroup:
    """Children started as fresh interpreters, each in its own session; all killed on exit.

    Use as a context manager: leaving the block (normally, on an error or on Ctrl-C) sends
    SIGKILL to every child's process group and reaps it, so nothing is left running.
    """

    def __init__(self):
        self.children = []

    def __enter__(self):
        self._old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
        return self

    def __exit__(self, *exc):
        self.kill_all()
        signal.signal(signal.SIGTERM, self._old_term)
        return False

    def start(self, argv, **popen_kwargs):
        """Start ``argv`` in a new session and return its Popen."""
        proc = subprocess.Popen(argv, start_new_session=True, **popen_kwargs)
        self.children.append(proc)
        return proc

    def wait_all(self, deadline, *, poll_s=0.05):
        """Wait until every child has exited or one has failed; return the failed ones.

        Returns as soon as a child exits with a non-zero code (the others are left to
        :meth:`kill_all`), so one failure does not cost the other children's timeouts.

        Raises
        ------
        TimeoutError
            If a child is still running at the wall-clock ``deadline``.
        """
        while True:
            codes = [p.poll() for p in self.children]
            failed = [p for p, code in zip(self.children, codes) if code not in (None, 0)]
            if failed or all(code is not None for code in codes):
                return failed
            if time.time() > deadline:
                running = [p.pid for p, code in zip(self.children, codes) if code is None]
                raise TimeoutError(f"{len(running)} children still running at the deadline")
            time.sleep(poll_s)

    def kill_all(self):
        """Kill every child's process group and reap the children."""
        for proc in self.children:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for proc in self.children:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def machine_info():
    """Return a dict describing this machine: nproc, cpu, ram_gb, python, zenoh, numpy, kernel."""
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    ram = _read_kb_fields("/proc/meminfo", ("MemTotal",)).get("MemTotal", 0.0) / MB
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "ram_gb": round(ram, 1),
        "python": platform.python_version(),
        "zenoh": _version("eclipse-zenoh"),
        "numpy": _version("numpy"),
        "kernel": platform.release(),
        "executable": sys.executable,
    }


def _version(dist):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None
