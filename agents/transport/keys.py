"""The key expressions of a swarm run, all under ``swarm/<run_id>``, and the run's tag.

:class:`Keys` names every key of one run (docs/transport.md, "Key expressions");
:func:`run_hash` is the 64-bit tag of the run id that every message header carries;
:func:`token_owner` reads who holds a liveliness token. :mod:`agents.transport.wire`
exports them too.
"""

import hashlib
import re

__all__ = ["MONITOR_TOKEN", "Keys", "check_run_id", "run_hash", "token_owner"]

_RUN_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")


#: :func:`token_owner` of the monitor's liveliness token.
MONITOR_TOKEN = "monitor"


def token_owner(key_expr, n):
    """Return who holds a liveliness token ``.../alive/<who>``: a sensor id, "monitor", or None.

    None for anything else (an id outside ``0..n-1``, a word that is not "monitor"): a token
    that is no part of the run.
    """
    who = str(key_expr).rsplit("/", 1)[-1]
    if who == MONITOR_TOKEN:
        return MONITOR_TOKEN
    if who.isdigit() and int(who) < n:
        return int(who)
    return None


def check_run_id(run_id):
    """Return ``run_id`` if it can be one chunk of a key expression, else raise ValueError."""
    if not isinstance(run_id, str) or not _RUN_ID.fullmatch(run_id):
        raise ValueError(f"--run-id: {run_id!r} must be 1-64 letters, digits, '_', '-' or '.'")
    return run_id


def run_hash(run_id):
    """Return the 64-bit tag of a run id carried in every header."""
    return int.from_bytes(hashlib.blake2b(run_id.encode(), digest_size=8).digest(), "little")


class Keys:
    """The key expressions of one run, all under ``swarm/<run_id>``."""

    def __init__(self, run_id):
        self.root = f"swarm/{check_run_id(run_id)}"
        #: The run's tag in every header.
        self.run = run_hash(run_id)
        self.control = f"{self.root}/control"
        self.progress = f"{self.root}/progress"
        self.all_telemetry = f"{self.root}/agent/*/telemetry"
        self.all_alive = f"{self.root}/alive/*"
        self.monitor_alive = f"{self.root}/alive/{MONITOR_TOKEN}"
        #: Rejoins: JOIN, ADMIT and REJOINED.
        self.join = f"{self.root}/join"
        #: The fusion's target estimate of every time step (tracking runs).
        self.estimate = f"{self.root}/estimate"
        #: The monitor's snapshots of the latest complete step (runs served with --foxglove).
        self.snapshot = f"{self.root}/snapshot"
        #: Every sensor's position at each step, whatever its cell (range links; 2-d and 3-d).
        self.all_positions = f"{self.root}/pos/**"

    def state(self, i):
        """Return the key of sensor ``i``'s round messages."""
        return f"{self.root}/agent/{i}/state"

    def telemetry(self, i):
        """Return the key of sensor ``i``'s per-step report (``i`` may be a word)."""
        return f"{self.root}/agent/{i}/telemetry"

    def alive(self, i):
        """Return the liveliness key of sensor ``i``."""
        return f"{self.root}/alive/{i}"

    def position(self, cell):
        """Return the key of the positions in spatial cell ``cell`` (integer indices; range links)."""
        return f"{self.root}/pos/" + "/".join(str(int(c)) for c in cell)

    def range(self, i):
        """Return the key of sensor ``i``'s range measurements (tracking runs)."""
        return f"{self.root}/agent/{i}/range"
