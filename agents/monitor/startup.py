"""Why a run's start-up failed, in one line: who never came up, who never became ready."""

from agents.results.ids import agent_ids

__all__ = ["startup_failure"]


def startup_failure(n, alive, ready, hello):
    """Return the reason of a start-up that ran out of time.

    Parameters
    ----------
    n : int
    alive, ready, hello : set of int
        The agents whose liveliness token, READY and handshake HELLO the monitor saw.
        An agent with none of the three never came up (it did not start, or cannot reach
        the router); one with a HELLO but no READY is stuck in the neighbour handshake.
    """
    everyone = set(range(n))
    never = everyone - alive - ready - hello
    stuck = everyone - ready - never
    parts = []
    if never:
        parts.append(f"{agent_ids(never)} never came up (no liveliness token, no READY)")
    if stuck:
        cause = " waiting for the first" if never else ""
        parts.append(f"{agent_ids(stuck)} did not finish the neighbour handshake{cause}")
    return "monitor: " + "; ".join(parts) + " within the start-up time"
