"""pipelines: the ``stewart`` runner -- steps the StewartPlatform FMU along a trajectory with fmpy and
logs every step to MCAP (Foxglove) and rerun (.rrd).

Modules: :mod:`.cli` (command line), :mod:`.runner` (the run loop), :mod:`.fmu_session` (FMI calls),
:mod:`.trajectories`, :mod:`.record` (per-step record and events), :mod:`.scene` (visual geometry),
:mod:`.mcap_sink`, :mod:`.rerun_sink`, :mod:`.pbwire` (vectorised protobuf encoding),
:mod:`.schemas` (the runner's protobuf messages), :mod:`.summary`, :mod:`.checks`.
"""
