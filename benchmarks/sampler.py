"""The processes of one ``swarm run``, sampled from /proc: roles, CPU time series, peak memory.

One pass over /proc per sample reads every process's parent, start time and CPU time;
the descendants of the run are classified by command line (launcher, monitor, agent,
fork server). An agent started by a fork server carries the server's command line, so a
process whose command line names a fork server is the server when its parent's does not,
and an agent when it does. Memory (``smaps_rollup`` is costly to read) is sampled less
often and for at most :data:`MEMORY_AGENTS` agents, spread over the run's agents.

Only the standard library and :mod:`procs`.
"""

import os
import re
import time

from procs import memory_of

__all__ = ["RunSampler", "cmdline", "descendants", "launched_at", "proc_table"]

AGENT_MARKERS = ("agents.agent", "swarm agent")
MONITOR_MARKERS = ("agents.monitor", "swarm monitor")
FORK_MARKERS = ("forkserver", "agents.spawner")
TICKS = os.sysconf("SC_CLK_TCK")
MEMORY_AGENTS = 32
_LAUNCHED_AT = re.compile(r"--launched-at (\S+)")


def proc_table():
    """Return ``{pid: (ppid, start_ticks, cpu_s)}`` of every process, from one pass over /proc."""
    table = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        table[int(entry)] = (int(fields[1]), int(fields[19]), (int(fields[11]) + int(fields[12])) / TICKS)
    return table


def descendants(table, root):
    """Return ``root`` (if alive) and every descendant of it in ``table`` (:func:`proc_table`)."""
    found = [root] if root in table else []
    children = {}
    for pid, (ppid, _, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    stack = [root]
    while stack:
        for child in children.get(stack.pop(), ()):
            found.append(child)
            stack.append(child)
    return found


def cmdline(pid):
    """Return the command line of ``pid`` as one string ("" if gone)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def launched_at(cmd):
    """Return the launcher's ``time.monotonic()`` at launch from a monitor's command line, or None."""
    found = _LAUNCHED_AT.search(cmd)
    return float(found.group(1)) if found else None


class RunSampler:
    """CPU time series of every process under ``root`` and peak memory of the agents.

    Parameters
    ----------
    root : int
        The pid of ``swarm run`` (the launcher and the embedded router).
    memory_period_s : float
        How often memory is read (each sample reads CPU times).
    """

    def __init__(self, root, *, memory_period_s=1.0):
        self.root = root
        self.memory_period_s = memory_period_s
        self.role, self.started, self.cmd = {}, {}, {}
        self.cpu = {}  # pid -> [(monotonic, cpu_s)]
        self.peak = {}  # pid -> memory_of() at its peak RSS
        self._last_memory = 0.0

    def sample(self):
        """Take one sample: new descendants classified, every CPU time recorded."""
        table = proc_table()
        now = time.monotonic()
        for pid in descendants(table, self.root):
            ppid, start, cpu = table[pid]
            if self.role.get(pid, "other") == "other":
                # Seen between fork and exec, a child still shows its parent's command line:
                # an unclassified process is looked at again at the next sample.
                self.cmd[pid] = cmdline(pid)
                self.role[pid] = "launcher" if pid == self.root else self._classify(pid, ppid)
                self.started.setdefault(pid, start)
            if self.started[pid] == start:
                self.cpu.setdefault(pid, []).append((now, cpu))
        if now - self._last_memory >= self.memory_period_s:
            self._last_memory = now
            self._sample_memory(table)

    def _classify(self, pid, ppid):
        cmd = self.cmd[pid]
        if any(m in cmd for m in FORK_MARKERS):
            parent = self.cmd.get(ppid) or cmdline(ppid)
            return "agent" if any(m in parent for m in FORK_MARKERS) else "forkserver"
        if any(m in cmd for m in MONITOR_MARKERS):
            return "monitor"
        return "agent" if any(m in cmd for m in AGENT_MARKERS) else "other"

    def _sample_memory(self, table):
        agents = sorted(p for p, r in self.role.items() if r == "agent" and p in table)
        if len(agents) > MEMORY_AGENTS:
            step = len(agents) / MEMORY_AGENTS
            agents = [agents[int(k * step)] for k in range(MEMORY_AGENTS)]
        for pid in agents + [p for p, r in self.role.items() if r in ("monitor", "launcher", "forkserver")]:
            mem = memory_of(pid)
            old = self.peak.get(pid)
            if mem["rss_mb"] is not None and (old is None or mem["rss_mb"] >= old["rss_mb"]):
                self.peak[pid] = mem

    def still_ours(self, pid):
        """Return whether ``pid`` is still the process seen (not a reused pid)."""
        start = self.started.get(pid)
        table_entry = proc_table().get(pid) if start is not None else None
        return table_entry is not None and table_entry[1] == start

    def monitor_cmdline(self):
        """Return the command line of the run's monitor ("" if not seen)."""
        return next((self.cmd[p] for p, r in self.role.items() if r == "monitor"), "")

    def cpu_s(self, role, t0=None, t1=None):
        """Return the CPU seconds of every process of ``role``, all their life or between two times.

        The times are ``time.monotonic()``; each process's CPU time is interpolated
        linearly between the samples around them.
        """
        total = 0.0
        for pid, series in self.cpu.items():
            if self.role.get(pid) != role:
                continue
            if t0 is None:
                total += series[-1][1]
            else:
                total += _interpolate(series, t1) - _interpolate(series, t0)
        return total

    def means(self):
        """Return the mean peak memory of the sampled agents (MB), their count and CPU totals."""
        agents = [m for p, m in self.peak.items() if self.role.get(p) == "agent"]
        out = {"agents_seen": sum(1 for r in self.role.values() if r == "agent"),
               "agents_sampled": len(agents)}
        for key in ("rss_mb", "private_mb", "pss_mb", "hwm_mb"):
            values = [m[key] for m in agents if m[key] is not None]
            out[key] = sum(values) / len(values) if values else None
        others = [m["pss_mb"] for p, m in self.peak.items()
                  if self.role.get(p) != "agent" and m["pss_mb"] is not None]
        out["pss_total_mb"] = (out["pss_mb"] * out["agents_seen"] + sum(others)
                               if out["pss_mb"] is not None else None)
        for role in ("launcher", "monitor", "agent", "forkserver"):
            out[f"cpu_s_{role}"] = self.cpu_s(role)
        return out


def _interpolate(series, t):
    if t <= series[0][0]:
        return series[0][1]
    for (ta, ca), (tb, cb) in zip(series, series[1:]):
        if t <= tb:
            return ca + (cb - ca) * (t - ta) / (tb - ta) if tb > ta else cb
    return series[-1][1]
