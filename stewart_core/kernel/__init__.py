"""The compiled C99 kernel of stewart_core (sources, generated layout header, Python binding)."""
