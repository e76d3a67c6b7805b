"""The start-up timeline of a run: ``SWARM_STARTUP_TRACE=DIR`` in the launcher's environment.

With the variable set, every process of a run on the processes engine (the launcher and
its embedded router, the fork server, the monitor and each agent) notes when it reaches
each step of the start-up, with the CPU time it has used so far (every thread of the
process: Zenoh's included), and writes them to ``DIR/<name>.tsv`` once START is behind
it: one line ``event<TAB>monotonic_s<TAB>cpu_s`` per step. ``time.monotonic()`` is the
machine's clock, the same in every process, so the files of one run line up with the
launcher's ``launch`` line. ``benchmarks/startup_timeline.py`` reads them.

Without the variable nothing is noted or written.
"""

import os
import sys
import time

__all__ = ["ENV", "forget", "mark", "write"]

ENV = "SWARM_STARTUP_TRACE"
_marks = []
#: The modules of the process that forked this one (None: not a forked child).
_inherited = None


def mark(event, when=None):
    """Note that this process reached ``event`` now (or at monotonic time ``when``)."""
    if os.environ.get(ENV):
        _marks.append((event, time.monotonic() if when is None else when, time.process_time()))


def forget():
    """Drop the events noted so far (a forked child: they are its parent's); note its modules.

    :func:`write` then also lists, on a line ``imported<TAB>name,name...``, the modules the
    child imported itself (each costs it CPU and private memory).
    """
    global _inherited
    _marks.clear()
    _inherited = set(sys.modules)


def write(name):
    """Write the events noted so far to ``$SWARM_STARTUP_TRACE/<name>.tsv`` (a no-op without it)."""
    folder = os.environ.get(ENV)
    if not folder or not _marks:
        return
    try:
        with open(os.path.join(folder, name.replace(" ", "-") + ".tsv"), "w") as fh:
            fh.writelines(f"{event}\t{t:.6f}\t{cpu:.6f}\n" for event, t, cpu in _marks)
            if _inherited is not None:
                fh.write("imported\t" + ",".join(sorted(set(sys.modules) - _inherited)) + "\n")
    except OSError:
        pass
    _marks.clear()
