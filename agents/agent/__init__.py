"""The sensor process: one OS process per sensor (``python -m agents.agent``).

- :mod:`agents.agent.process` — the life of the process (:func:`run_agent`);
- :mod:`agents.agent.roles` — which link and loop a run plan asks for;
- :mod:`agents.agent.sensor` — the dac / all-to-all loop;
- :mod:`agents.agent.robust` — the loop that survives faults (estimator ``"flow"``, ``[faults]``);
- :mod:`agents.agent.tracking` — a tracking run's sensor (Algorithm 1);
- :mod:`agents.agent.exits` — leaving early and reporting a silent neighbour.
"""
