"""The closed loop of issue 23 as a co-simulation system: pose source, inverse dynamics (feedforward),
controller and plant FMUs, described as an SSP 1.0 package (:mod:`systems.ssp`) and an OSP system
structure (:mod:`systems.osp`), run on libcosim or Ecos (:mod:`systems.engines`).  The loop itself
(components, connections, parameter values) is defined once, in :mod:`systems.loop`."""
