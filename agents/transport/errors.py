"""How a wait on the transport ends when no message comes."""

__all__ = ["Aborted", "WaitTimeout"]


class WaitTimeout(RuntimeError):
    """A wait for a message overran ``timeout_s``."""


class Aborted(RuntimeError):
    """The run was aborted by a control message."""
