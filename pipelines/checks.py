"""``stewart check``: verify a run's log files with independent readers.

* run.mcap: read back with the mcap reader (``validate_crcs=True``): summary section and
  statistics present, every chunk zstd-compressed and indexed, every message decodable;
  then ``rerun mcap check``.
* run.rrd: ``rerun rrd verify`` (footers included).
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path


def check_mcap(path: Path) -> list[str]:
    """Problems found reading ``path`` back (empty list: fine)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    problems: list[str] = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            return ["no summary section (the file was not finalised)"]
        if summary.statistics is None:
            problems.append("no statistics record")
        if not summary.chunk_indexes:
            problems.append("no chunk indexes")
        for ci in summary.chunk_indexes:
            if ci.compression != "zstd":
                problems.append(f"chunk at {ci.chunk_start_offset} is not zstd-compressed ({ci.compression!r})")
            if not ci.message_index_offsets:
                problems.append(f"chunk at {ci.chunk_start_offset} has no message indexes")
        count = 0
        for _schema, _channel, _message, _decoded in reader.iter_decoded_messages(log_time_order=False):
            count += 1
        if summary.statistics is not None and count != summary.statistics.message_count:
            problems.append(f"read {count} messages, statistics say {summary.statistics.message_count}")
    return problems


def _tool(cmd: list[str]) -> tuple[bool, str]:
    if shutil.which(cmd[0]) is None:
        return False, f"{cmd[0]} is not on PATH"
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    out = (proc.stdout + proc.stderr).strip().splitlines()
    return proc.returncode == 0, (out[-1] if out else "")


def check_run(run_dir: Path, echo: Callable[[str], None]) -> bool:
    """Check the files of one run directory; report through ``echo``; True if all is well."""
    ok = True
    found = False
    mcap = run_dir / "run.mcap"
    if mcap.exists():
        found = True
        problems = check_mcap(mcap)
        echo(f"{mcap}: " + ("read back with CRC validation: ok" if not problems else "; ".join(problems)))
        ok &= not problems
        good, last = _tool(["rerun", "mcap", "check", str(mcap)])
        echo(f"{mcap}: rerun mcap check: {'ok' if good else 'FAILED'} {last}")
        ok &= good
    rrd = run_dir / "run.rrd"
    if rrd.exists():
        found = True
        good, last = _tool(["rerun", "rrd", "verify", str(rrd)])
        echo(f"{rrd}: rerun rrd verify: {'ok' if good else 'FAILED'} {last}")
        ok &= good
    if not found:
        echo(f"{run_dir}: no run.mcap or run.rrd")
        return False
    return ok


# --------------------------------------------------------------------------------------------
# reading logs back (tests and tools)


def read_mcap_topic(path: Path, topic: str) -> list[tuple[int, object]]:
    """(log_time [ns], decoded protobuf message) of every message on ``topic``, CRCs validated."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return [(m.log_time, decoded) for _s, _c, m, decoded in reader.iter_decoded_messages(topics=[topic])]


def read_rrd_scalars(path: Path, entity: str) -> tuple:
    """(step index, value) of the Scalars logged at ``entity`` of an .rrd, sorted by step."""
    import numpy as np
    from rerun.chunk import RrdReader

    steps, values = [], []
    for chunk in RrdReader(path).stream().to_chunks():
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if "step" not in names or "Scalars:scalars" not in names:
            continue
        steps.append(np.asarray(rb.column(names.index("step")).cast("int64")))
        col = rb.column(names.index("Scalars:scalars"))
        values.append(np.asarray(col.flatten()))
    if not steps:
        return np.zeros(0, np.int64), np.zeros(0)
    s, v = np.concatenate(steps), np.concatenate(values)
    order = np.argsort(s, kind="stable")
    return s[order], v[order]
