"""The launcher's child processes: each in its own session, all removed on exit.

A child is a ``subprocess.Popen``, or an agent forked by the fork server
(:class:`agents.engines.forked.ForkedChild`, the same face).
"""

import os
import signal
import subprocess
import time

__all__ = ["Children"]

TERM_GRACE_S = 2.0


class Children:
    """Start children in their own process groups and remove every one of them on exit.

    Used as a context manager: leaving the block (normally, on an error, on Ctrl-C or
    SIGTERM) sends SIGTERM to every group still alive, then SIGKILL after a grace period.

    Parameters
    ----------
    folder : str
        Where each child's stderr is kept (``<name>.err``).
    """

    def __init__(self, folder):
        self.folder = folder
        self.procs = {}
        #: Child name -> when it was first seen ended (time.monotonic()), by :meth:`note_exits`.
        self.exited_at = {}
        #: Children still running when :meth:`stop_all` removed them.
        self.stopped = set()
        #: The fork server (:class:`agents.engines.forked.ForkServer`) once started, or None.
        self.fork_server = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.stop_all()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return False

    def start(self, name, argv):
        """Start ``argv`` as child ``name``; return its Popen."""
        with open(self._err_path(name), "wb") as err:
            proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=err, start_new_session=True)
        self.procs[name] = proc
        return proc

    def start_fork_server(self, scenario_path):
        """Start the fork server of the run's agents; return it, or None if it does not come up.

        Its log is kept as ``fork-server.err`` (in :meth:`logs` when it wrote anything, also
        when it did not come up and the agents were started without it).
        """
        from agents.engines.forked import ForkServer

        try:
            self.fork_server = ForkServer(scenario_path, self._err_path("fork server"))
        except (RuntimeError, OSError):
            self.fork_server = None
        return self.fork_server

    def start_forked(self, name, **agent):
        """Fork child ``name`` from the fork server (``agent``: its request); return its ForkedChild."""
        proc = self.fork_server.start(name, self._err_path(name), **agent)
        self.procs[name] = proc
        return proc

    def wait_for(self, proc, timeout_s):
        """Wait up to ``timeout_s`` for one child; return its exit code or None."""
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop_all(self):
        """Remove every child: SIGTERM to each live group, then SIGKILL after a grace period.

        The fork server is told first that no more agents come (so every agent it forks
        has a pid to signal), and waited for last.
        """
        if self.fork_server is not None:
            self.fork_server.close()
        try:
            self._stop_children()
        finally:
            if self.fork_server is not None:
                self.fork_server.stop()

    def _stop_children(self):
        live = [p for p in self.procs.values() if p.poll() is None]
        self.stopped.update(name for name, p in self.procs.items() if p in live)
        for proc in live:
            _signal_group(proc, signal.SIGTERM)
            _signal_group(proc, signal.SIGCONT)  # a frozen (SIGSTOP) child can then end at once
        deadline = time.monotonic() + TERM_GRACE_S
        for proc in live:
            self.wait_for(proc, max(deadline - time.monotonic(), 0.01))
        for proc in self.procs.values():
            # The group may hold a grandchild even when the child itself is gone.
            _signal_group(proc, signal.SIGKILL)
            if proc.poll() is None:
                proc.wait()

    def note_exits(self):
        """Record when each child that has ended was first seen ended (the first failures explain the rest)."""
        now = time.monotonic()
        for name, proc in self.procs.items():
            if name not in self.exited_at and proc.poll() is not None:
                self.exited_at[name] = now

    def logs(self):
        """Return ``{file name: stderr text}`` of every child that wrote anything (``agent-3.log``...)."""
        out = {}
        for name in [*self.procs, "fork server"]:  # the server's log, if it was started and wrote anything
            try:
                with open(self._err_path(name), "rb") as fh:
                    text = fh.read().decode(errors="replace")
            except OSError:
                continue
            if text.strip():
                out[name.replace(" ", "-") + ".log"] = text
        return out

    def last_error(self, name):
        """Return the last non-empty line a child wrote to stderr ("" if none)."""
        try:
            with open(self._err_path(name), "rb") as fh:
                lines = [ln.strip() for ln in fh.read().decode(errors="replace").splitlines() if ln.strip()]
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def failures(self, *, expected=(0, 130), skip=("monitor",), limit=3):
        """Return a one-line account of the children that died or exited with an error.

        The first to end come first: they usually explain the others.

        Exit codes in ``expected`` (done, or ended on request), the children named in
        ``skip`` (whose own report is elsewhere) and those that :meth:`stop_all` ended are
        left out.
        """
        self.note_exits()
        ours = (-signal.SIGTERM, -signal.SIGKILL)  # the clean-up's own signals explain nothing
        bad = [(name, p.returncode) for name, p in self.procs.items()
               if p.returncode not in (None, *expected) and name not in skip
               and not (name in self.stopped and p.returncode in ours)]
        bad.sort(key=lambda item: self.exited_at.get(item[0], float("inf")))  # the first to end first
        parts = [_account(name, code, self.last_error(name)) for name, code in bad[:limit]]
        if len(bad) > limit:
            parts.append(f"and {len(bad) - limit} more")
        return "; ".join(parts)

    def _err_path(self, name):
        return os.path.join(self.folder, name.replace(" ", "-") + ".err")


def _account(name, code, last_line):
    if code < 0:
        return f"{name} was killed by {signal.Signals(-code).name}"
    return f"{name} exited {code}" + (f": {last_line}" if last_line else "")


def _signal_group(proc, sig):
    if proc.pid is None:  # a forked child not forked yet
        return
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
