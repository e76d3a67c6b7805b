"""How a wait on the transport ends when no message comes; zenoh's errors for people."""

import re

__all__ = ["Aborted", "WaitTimeout", "zenoh_message"]

#: `` at /root/.cargo/.../orchestrator.rs:388`` (or in brackets) in zenoh's error texts.
_RUST_PLACE = re.compile(r"\s*\(\S+\.rs:\d+(?::\d+)?\)|\s*(?:at\s+)?\S+\.rs:\d+(?::\d+)?")


def zenoh_message(exc):
    """Return a zenoh error's text without the Rust source places it quotes.

    >>> zenoh_message("Unable to connect to any of [tcp/127.0.0.1:9]. Timeout! at /root/.cargo/x/orchestrator.rs:388.")
    'Unable to connect to any of [tcp/127.0.0.1:9]. Timeout!'
    >>> zenoh_message("bad locator (src/a.rs:3:4)")
    'bad locator'
    """
    return _RUST_PLACE.sub("", str(exc)).rstrip(" .")


class WaitTimeout(RuntimeError):
    """A wait for a message overran ``timeout_s``."""


class Aborted(RuntimeError):
    """The run was aborted by a control message."""
