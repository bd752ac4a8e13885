"""FMI 2.0 Co-Simulation FMU of the Stewart-platform inverse dynamics.

``python -m fmu.build`` writes the native C FMU ``fmu/build/StewartPlatform.fmu`` (``--pythonfmu``: the
pythonfmu build); :mod:`fmu.stewart_platform_interface` defines the variables of both;
``python -m fmu.interface --markdown`` documents them.
"""
