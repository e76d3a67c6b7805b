"""How a sensor leaves a run early, and what it tells the monitor before it gives up."""

from agents.transport.errors import WaitTimeout

__all__ = ["EXIT_LEFT", "Isolated", "ScheduledExit", "report_failure", "report_silence"]

#: Exit code of an agent that left the run as ``faults.crashes`` (mode "exit") asked.
EXIT_LEFT = 3


class ScheduledExit(RuntimeError):
    """``faults.crashes`` asks this sensor to leave the run now (mode "exit")."""


class Isolated(RuntimeError):
    """Every neighbour of this sensor left while other sensors live."""


def report_failure(link, exc):
    """Before an agent gives up: send its queued telemetry and, after a timed-out wait, a SILENT
    report naming the neighbour it waited for (best effort, never raises)."""
    try:
        link.flush()
    except Exception:  # noqa: BLE001 - the session may be going down
        return
    if isinstance(exc, WaitTimeout):
        report_silence(link, exc)


def report_silence(link, exc):
    """Tell the monitor which neighbour a timed-out wait was for (best effort, never raises)."""
    neighbour = getattr(exc, "neighbour", None)
    if neighbour is None and hasattr(link, "departures"):
        return  # a RobustLink names the neighbour itself; anything else is not a silence
    if neighbour is None:
        key = link.watchdog.waiting_key or ""
        parts = key.split("/")
        if len(parts) < 2 or not parts[-2].isdigit() or parts[-1] != "state":
            return
        neighbour = int(parts[-2])
    try:
        link.silent(neighbour, getattr(exc, "step", -1), getattr(exc, "round", -1))
    except Exception:  # noqa: BLE001 - the session may be going down
        pass
