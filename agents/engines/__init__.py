"""The engines that run a scenario: ``reference`` (one process) and ``processes`` (the launcher).

- :mod:`agents.engines.reference` — the whole swarm in this process
  (:mod:`~agents.engines.reference_faults`, :mod:`~agents.engines.reference_tracking`);
- :mod:`agents.engines.launcher` — one process per sensor plus the monitor, over Zenoh
  (:mod:`~agents.engines.children`, :mod:`~agents.engines.killer`, :mod:`~agents.engines.progress`).
"""
