"""stewart sweep: parameter and trajectory studies of the StewartPlatform FMU on Dask.

* :mod:`sweeps.design`    -- the sweep file (TOML): parsing, validation, expansion into cases;
* :mod:`sweeps.case`      -- one case = one FMU co-simulation through fmpy, with per-leg metrics;
* :mod:`sweeps.cluster`   -- running the cases on a Dask cluster, persisting and resuming;
* :mod:`sweeps.results`   -- the Parquet table, the PNG plots and the Markdown report;
* :mod:`sweeps.workspace` -- the FMU-free workspace maps from the batch kernel;
* :mod:`sweeps.cli`       -- ``stewart-sweep`` / ``python -m sweeps``.
"""

#: Seconds a ``--scheduler`` has to answer before the command gives up (one line, exit 2); here,
#: not in sweeps.cluster, so that ``--help`` names it without importing Dask.
SCHEDULER_TIMEOUT_S = 10.0
