"""How a sensor leaves a run early, and what it tells the monitor before it gives up."""

from agents.transport.errors import WaitTimeout
from agents.transport.wire import DIVERGED_WHAT
from consensus.problem.divergence import finite_floats

__all__ = ["EXIT_DIVERGED", "EXIT_LEFT", "Diverged", "Isolated", "ScheduledExit", "Unheard",
           "check_finite", "report_failure", "report_silence"]

#: Exit code of an agent that left the run as ``faults.crashes`` (mode "exit") asked.
EXIT_LEFT = 3
#: Exit code of an agent whose position or estimate stopped being finite (it told the monitor).
EXIT_DIVERGED = 4


class Diverged(ArithmeticError):
    """This sensor's position (``what = 0``) or estimate (``what = 1``) of ``step`` is not finite."""

    def __init__(self, i, step, what):
        super().__init__(f"sensor {i}: {DIVERGED_WHAT[what]} at step {step}; control.step is probably too large")
        self.step, self.what = step, what


def check_finite(i, step, s_i, G_hat_i=None):
    """Raise :class:`Diverged` when sensor ``i``'s position or estimate of ``step`` is not finite."""
    if not finite_floats(s_i):
        raise Diverged(i, step, 0)
    if G_hat_i is not None and not finite_floats(G_hat_i):
        raise Diverged(i, step, 1)


class ScheduledExit(RuntimeError):
    """``faults.crashes`` asks this sensor to leave the run now (mode "exit")."""


class Isolated(RuntimeError):
    """Every neighbour of this sensor left while other sensors live."""


class Unheard(Isolated):
    """Range links: the links of ``step`` cannot be decided alike with ``sensor`` (``what``, see
    :data:`agents.transport.wire.UNHEARD_WHAT`)."""

    def __init__(self, message, sensor, step, what):
        super().__init__(message)
        self.sensor, self.step, self.what = sensor, step, what


def report_failure(link, exc):
    """Before an agent gives up: send its queued telemetry and, after a timed-out wait, a SILENT
    report naming the neighbour it waited for, or after a divergence a DIVERGED report (best
    effort, never raises)."""
    try:
        link.flush()
        if isinstance(exc, Diverged):
            link.diverged(exc.step, exc.what)
        elif isinstance(exc, Unheard):
            link.unheard(exc.sensor, exc.step, exc.what)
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
