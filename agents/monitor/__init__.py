"""The monitor process (``python -m agents.monitor``): it starts a run, collects every
agent's telemetry, watches for departures and silences, runs a tracking run's fusion, and
builds the result.

- :mod:`agents.monitor.run` — the process (:func:`run_monitor`) and the result it builds;
- :mod:`agents.monitor.monitor` — its Zenoh side and the phases of a run;
- :mod:`agents.monitor.collector` — every agent's telemetry, step by step;
- :mod:`agents.monitor.faultwatch` — departures and silences, and the verdict on each;
- :mod:`agents.monitor.fusion` — a tracking run's EKF (Algorithm 1), on a thread;
- :mod:`agents.monitor.tracking` — the tracking result built from the fusion.
"""
