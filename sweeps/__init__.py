"""stewart sweep: parameter and trajectory studies of the StewartPlatform FMU on Dask.

* :mod:`sweeps.design`    -- the sweep file (TOML): parsing, validation, expansion into cases;
* :mod:`sweeps.case`      -- one case = one FMU co-simulation through fmpy, with per-leg metrics;
* :mod:`sweeps.cluster`   -- running the cases on a Dask cluster, persisting and resuming;
* :mod:`sweeps.results`   -- the Parquet table, the PNG plots and the Markdown report;
* :mod:`sweeps.workspace` -- the FMU-free workspace maps from the batch kernel;
* :mod:`sweeps.cli`       -- ``stewart-sweep`` / ``python -m sweeps``.
"""
