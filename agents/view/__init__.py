"""Seeing a swarm: the live view in the browser, animations, run comparison and summaries.

- :mod:`agents.view.live`: ``swarm run --view`` and ``swarm view``: a local web page that
  shows a run as it goes, fed by an extra Zenoh client (:mod:`agents.view.feed`) over the
  model of :mod:`agents.view.model`, served by :mod:`agents.view.server` (Starlette and
  uvicorn, the optional extra ``view``).
- :mod:`agents.view.folder`: reading a results folder back.
- :mod:`agents.view.show`, :mod:`agents.view.compare`, :mod:`agents.view.animate`: the
  ``swarm show``, ``swarm compare`` and ``swarm animate`` commands.
"""

__all__ = ["INSTALL_HINT", "ViewUnavailable", "require_web"]

#: How to get the optional packages of the live view.
INSTALL_HINT = 'pip install -e ".[view]"  (or: pip install "sensor-swarm[view]")'


class ViewUnavailable(RuntimeError):
    """The optional packages of the live view (starlette, uvicorn) are not installed."""


def require_web():
    """Raise :class:`ViewUnavailable` (one line, with the install command) without the extra."""
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise ViewUnavailable(f"the live view needs the optional packages of the extra 'view' "
                              f"({exc.name} is missing): {INSTALL_HINT}") from None
