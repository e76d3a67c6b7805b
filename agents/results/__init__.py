"""What a run leaves: its :class:`~agents.results.runresult.RunResult`, the numbers, the folder.

- :mod:`agents.results.runresult` — what an engine hands back;
- :mod:`agents.results.summary` — ``summary.json`` blocks and ``timeseries.csv`` rows
  (:mod:`~agents.results.survivors` for runs with departures);
- :mod:`agents.results.folder` — the results folder (:mod:`~agents.results.atomic` writes);
- :mod:`agents.results.console` — the summary printed at the end of a run;
- :mod:`agents.results.plots`, :mod:`agents.results.tracking` — figures, tracking files.
"""
