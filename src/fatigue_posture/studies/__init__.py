"""Studies described by experiment files: many cases of one task, run and tabulated.

* :mod:`.schema` — typed leaves and key checks; :mod:`.spec` — case specs and their model and task;
* :mod:`.load` — reading experiment files; :mod:`.run` — running all their studies;
* :mod:`.sweep` — grids and lists of cases; :mod:`.uncertainty` — Monte Carlo over F and R;
  :mod:`.maxload_study` — the maximum-load curve;
* :mod:`.engine` — serial and local-process executors; :mod:`.cluster` — Dask (bounded connection, quiet logs);
  :mod:`.table` — the results table (whole rows, fingerprints, resume).
"""
