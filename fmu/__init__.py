"""FMI 2.0 Co-Simulation FMU of the Stewart-platform inverse dynamics (built with pythonfmu).

``python -m fmu.build`` writes ``fmu/build/StewartPlatform.fmu``; :mod:`fmu.stewart_platform_interface`
defines its variables; ``python -m fmu.interface --markdown`` documents them.
"""
