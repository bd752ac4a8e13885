"""pipelines.blas_threads: the command processes load numpy with one BLAS thread (no thread left to
spin on the core a study's second process needs), unless the user chose a number."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from pipelines.blas_threads import BLAS_THREAD_VARIABLES

PROBE = """
import json, os, sys
{imports}
print(json.dumps({{"threads": len(os.listdir("/proc/self/task")),
                  "env": {{n: os.environ.get(n) for n in {names!r}}}}}))
"""


#: Every variable OpenBLAS sizes its threads by (a Dask nanny sets some in the process that started it).
READ_BY_OPENBLAS = (*BLAS_THREAD_VARIABLES, "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def probe(imports: str, **env: str) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in READ_BY_OPENBLAS}
    out = subprocess.run([sys.executable, "-c", PROBE.format(imports=imports, names=BLAS_THREAD_VARIABLES)],
                         env={**clean, **env}, capture_output=True, text=True, check=True, timeout=300)
    return json.loads(out.stdout)


def test_the_commands_load_numpy_with_one_blas_thread():
    plain = probe("import numpy")
    assert plain["env"] == dict.fromkeys(BLAS_THREAD_VARIABLES)
    if (os.cpu_count() or 1) > 1:
        assert plain["threads"] > 1        # numpy alone starts BLAS threads here: the probe can tell
    for command in ("import sweeps.cli", "import pipelines.cli"):
        got = probe(command + "\nimport numpy")
        assert got["threads"] == 1, command
        assert got["env"] == dict.fromkeys(BLAS_THREAD_VARIABLES, "1"), command


def test_the_users_choice_is_kept_and_a_loaded_numpy_is_left_alone():
    got = probe("import sweeps.cli", OPENBLAS_NUM_THREADS="2")
    assert got["env"]["OPENBLAS_NUM_THREADS"] == "2"
    late = probe("import numpy\nimport sweeps.cli")        # too late to change numpy's threads
    assert late["env"] == dict.fromkeys(BLAS_THREAD_VARIABLES)
