"""One BLAS thread in the project's command processes (``stewart``, ``stewart-sweep``).

numpy's OpenBLAS starts a server thread per further core when it is loaded, and that thread spins
(polls for work) for about 0.1 s before it sleeps.  The project's matrices are 6 x 6 and 3 x 3, so a
BLAS thread never pays; on a 2-core machine the spinning thread takes a core from the study's
second process instead: in the payload example (docs/sweeps.md) it was 100 ms of CPU, from numpy's
import into the cases, measured with ``perf record`` (``blas_thread_server``).  Dask's nanny sets
the same for its workers (``distributed.nanny.pre-spawn-environ``).

:func:`single_threaded_blas` must run before numpy is imported (the library reads its environment
when it is loaded), so the command modules call it first; a value the user set is kept.  Child
processes inherit it (a local cluster's workers, which Dask sets so anyway).
"""

from __future__ import annotations

import os
import sys

#: The environment variables that size the BLAS thread pool of numpy's builds (OpenBLAS: the PyPI
#: wheels; MKL: some distributions').
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas() -> bool:
    """Ask for one BLAS thread unless the user chose a number; False when it is too late (numpy is
    already imported: its BLAS keeps the threads it started)."""
    if "numpy" in sys.modules:
        return False
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    return True
