"""``stewart check``: verify a run's log files with independent readers, and that they agree.

* run.mcap: read back with the mcap reader (``validate_crcs=True``): summary section and
  statistics present, every chunk zstd-compressed and indexed, every message decodable, every
  attachment present with the SHA-256 that ``stewart.run`` records;
  then ``rerun mcap check``.
* run.rrd: ``rerun rrd verify`` (footers included), then the steps it holds read back.
* summary.json: readable and complete (:func:`pipelines.summary.read_summary`).
* Counts: the steps in run.mcap (``/status`` messages) and run.rrd, the summary's ``steps_done``
  and what the log writer confirmed (``steps_logged``) must all agree; an empty file, a missing
  summary or any mismatch fails the check.  A damaged file is a problem reported in one line,
  never a traceback.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Callable
from pathlib import Path

from .errors import described
from .record import MCAP_COMPRESSIONS


def check_mcap(path: Path) -> list[str]:
    """Problems found reading ``path`` back (empty list: fine)."""
    try:
        if path.stat().st_size == 0:
            return ["empty file"]
        return _check_mcap(path)
    except Exception as exc:  # noqa: BLE001 -- a damaged file makes the mcap reader raise anything
        return [f"damaged or unfinalised file ({described(exc)})"]


def _check_mcap(path: Path) -> list[str]:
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
        if not summary.chunk_indexes and (summary.statistics is None or summary.statistics.message_count):
            problems.append("no chunk indexes")      # (a run stopped before its first step has no chunk)
        for ci in summary.chunk_indexes:
            if ci.compression not in MCAP_COMPRESSIONS:
                problems.append(f"chunk at {ci.chunk_start_offset} is not compressed with "
                                f"{' or '.join(MCAP_COMPRESSIONS)} ({ci.compression!r})")
            if not ci.message_index_offsets:
                problems.append(f"chunk at {ci.chunk_start_offset} has no message indexes")
        count = 0
        for _schema, _channel, _message, _decoded in reader.iter_decoded_messages(log_time_order=False):
            count += 1
        problems.extend(_check_attachments(reader))
        if summary.statistics is not None and count != summary.statistics.message_count:
            problems.append(f"read {count} messages, statistics say {summary.statistics.message_count}")
    return problems


def _check_attachments(reader) -> list[str]:
    """Every attachment named in ``stewart.run``'s ``attachments`` is there, with that SHA-256."""
    import hashlib
    import json

    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    want = json.loads(meta.get("stewart.run", {}).get("attachments", "{}"))
    have = {a.name: hashlib.sha256(a.data).hexdigest() for a in reader.iter_attachments()}
    problems = [f"attachment {name} is missing" for name in want if name not in have]
    problems += [f"attachment {name} is damaged (SHA-256 {have[name][:12]}... instead of {digest[:12]}...)"
                 for name, digest in want.items() if name in have and have[name] != digest]
    return problems


def _rerun(*args: str) -> tuple[bool, str]:
    """Run the installed rerun-sdk's ``rerun`` (not one on PATH: :mod:`pipelines.tools`)."""
    from .errors import UserError
    from .tools import rerun_exe

    try:
        cmd = [rerun_exe(), *args]
    except UserError as exc:
        return False, str(exc)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    out = re.sub(r"\x1b\[[0-9;]*m", "", proc.stdout + proc.stderr).strip().splitlines()
    return proc.returncode == 0, (out[-1] if out else "")


def mcap_steps(path: Path) -> int:
    """Steps in a finalised run.mcap: its ``/status`` message count (one per step)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError("no statistics")
    ids = [cid for cid, ch in summary.channels.items() if ch.topic == "/status"]
    return sum(summary.statistics.channel_message_counts.get(cid, 0) for cid in ids)


def rrd_steps(path: Path) -> int:
    """Distinct steps in an .rrd (read from its ``/plots/status`` column)."""
    import numpy as np

    steps, _ = read_rrd_scalars(path, "/plots/status")
    return int(np.unique(steps).size)


def rrd_footer_problem(path: Path) -> str:
    """Why ``path`` has no readable footer (empty string: it has one).  A finalised rrd ends in a
    footer with the manifest of its chunks, so an rrd cut anywhere -- even by its last byte -- has
    none; ``rerun rrd verify`` passes such a file (it reads up to the last complete message)."""
    import warnings

    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # the reader warns about a missing footer, then store() raises
            RrdReader(path).store()
    except Exception as exc:  # noqa: BLE001 -- a damaged file makes the reader raise anything
        return f"no footer: the file is truncated or was not finalised ({type(exc).__name__})"
    return ""


def _missing_logs(run_dir: Path) -> list[Path]:
    """The log files summary.json lists (``run.files``) that are not in ``run_dir``; a missing or
    malformed summary is reported later, on its own."""
    import json

    try:
        files = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))["run"]["files"]
        names = [Path(v).name for k, v in files.items() if k != "summary"]
    except Exception:  # noqa: BLE001 -- read_summary below names what is wrong with the summary
        return []
    return [run_dir / name for name in names if not (run_dir / name).exists()]


def _summary_kind(path: Path) -> str:
    """``summary.json``'s ``kind`` ("system" for a system run's, written by pipelines/system_log.py;
    "run" for `stewart run`'s, which has none); a file that cannot be read is left to the reader."""
    import json

    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except Exception:  # noqa: BLE001 -- the summary's reader names what is wrong
        return "run"
    return doc.get("kind", "run") if isinstance(doc, dict) else "run"


def check_run(run_dir: Path, echo: Callable[[str], None]) -> bool:
    """Check the files of one run directory; report through ``echo``; True if all is well."""
    from .summary import SummaryError, read_summary

    ok = True
    counts: dict[str, int] = {}
    mcap = run_dir / "run.mcap"
    rrd = run_dir / "run.rrd"
    if not mcap.exists() and not rrd.exists():
        echo(f"{run_dir}: no run.mcap or run.rrd")
        return False
    for path in _missing_logs(run_dir):
        echo(f"{path}: missing (summary.json lists it among the run's files)")
        ok = False
    if mcap.exists():
        problems = check_mcap(mcap)
        echo(f"{mcap}: " + ("read back with CRC validation: ok" if not problems else "; ".join(problems)))
        ok &= not problems
        if not problems:
            good, last = _rerun("mcap", "check", str(mcap))
            # the tool's last line explains a failure; on success it is a row of its table, so say ok
            echo(f"{mcap}: rerun mcap check: {'ok' if good else 'FAILED: ' + last}")
            ok &= good
            counts["mcap"] = mcap_steps(mcap)
    if rrd.exists():
        if rrd.stat().st_size == 0:
            echo(f"{rrd}: empty file")
            ok = False
        else:
            good, last = _rerun("rrd", "verify", str(rrd))
            echo(f"{rrd}: rerun rrd verify: {'ok' if good else 'FAILED: ' + last}")
            ok &= good
            if good and (problem := rrd_footer_problem(rrd)):
                echo(f"{rrd}: {problem}")
                good = ok = False
            if good:
                try:
                    counts["rrd"] = rrd_steps(rrd)
                except Exception as exc:  # noqa: BLE001 -- a damaged file makes the reader raise anything
                    echo(f"{rrd}: cannot read the steps back ({described(exc)})")
                    ok = False
    try:
        if _summary_kind(run_dir / "summary.json") == "system":
            from .system_log import read_system_summary

            doc = read_system_summary(run_dir / "summary.json")
            echo(f"{run_dir}: a system run (closed loop, engine {doc['run'].get('engine', '?')}): its steps are "
                 "the communication points")
        else:
            doc = read_summary(run_dir / "summary.json")
    except SummaryError as exc:
        echo(str(exc))
        return False
    run = doc["run"]
    done, logged = run["steps_done"], run.get("steps_logged", {})
    for kind, held in counts.items():
        claims = {"steps_done": done, **({f"steps_logged.{kind}": logged[kind]} if kind in logged else {})}
        wrong = {k: v for k, v in claims.items() if v != held}
        if wrong:
            ok = False
            echo(f"{run_dir / f'run.{kind}'}: holds {held} steps but summary.json says "
                 + ", ".join(f"{k} = {v}" for k, v in wrong.items()))
        else:
            echo(f"{run_dir / f'run.{kind}'}: {held} steps, as summary.json says")
        if held == 0 and done > 0:
            ok = False
    if doc["status"]["steps"] != done:
        ok = False
        echo(f"{run_dir / 'summary.json'}: status.steps = {doc['status']['steps']} but run.steps_done = {done}")
    if run.get("failed"):
        echo(f"{run_dir}: note: the run ended early: {run['failed']}")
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
    """(step index (n,), values (n, k)) of the Scalars logged at ``entity`` of an .rrd (k values
    per row: 6 legs for the leg plots, 2 for ``/plots/status``), sorted by step."""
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
        values.append(np.array(col.to_pylist(), dtype=float).reshape(len(rb), -1))
    if not steps:
        return np.zeros(0, np.int64), np.zeros((0, 0))
    s, v = np.concatenate(steps), np.concatenate(values)
    order = np.argsort(s, kind="stable")
    return s[order], v[order]
