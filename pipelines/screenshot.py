"""``stewart view RUN --screenshot FILE.png [--at T]``: a picture of a run in rerun's viewer, headless.

How: a temporary copy of the recording, cut after sim time T (every chunk's rows with ``sim_time``
<= T; static data and properties kept), with the run's blueprint (rerun_sink.blueprint, the plot
ranges read back from the recording); a headless rerun viewer (``rerun --headless --port P``) of
our own, driven through rerun's viewer-control API (``rerun.Viewer``): open the copy, turn the
notification toasts off, put the time cursor at T (paused), take the screenshot, quit.  (rerun 0.47
dropped the blueprint's ``play_state``, and ``--screenshot-to`` starts playing from the beginning,
so the cursor cannot be placed without that API.)  The viewer runs with a temporary HOME: the
settings it saves stay out of the user's own.

Software rendering (no GPU, no display): rerun's headless viewer draws through wgpu, which finds
Mesa's CPU Vulkan driver (lavapipe/llvmpipe) -- on Debian ``apt-get install -y mesa-vulkan-drivers``;
no X server is needed.  It warns "Software rasterizer detected", which is expected.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import UserError, described

#: Longest a headless screenshot may take [s] (software rendering of a 1600x1100 window: ~1-5 s).
TIMEOUT_S = 180.0
#: Longest the headless viewer may take to answer its first request [s].
START_TIMEOUT_S = 30.0
DEFAULT_SIZE = "1600x1100"


def _cut_copy(rrd: Path, out: Path, at_s: float | None) -> int:
    """Write to ``out`` the recording of ``rrd`` up to sim time ``at_s`` [s] (None: all) with the
    run's blueprint.  Returns the sim time [ns] of the last row kept."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import rerun as rr
    from rerun.chunk import Chunk, RrdReader

    from .checks import read_rrd_scalars
    from .rerun_sink import APPLICATION_ID, PLOTS, blueprint, plot_range

    if at_s is not None and not (np.isfinite(at_s) and at_s >= 0):
        raise UserError(f"--at must be a sim time >= 0 [s], got {at_s}")
    limit = None if at_s is None else round(at_s * 1e9)
    chunks, last, timed = [], 0, False
    recording_id = None
    for chunk in RrdReader(rrd).stream().to_chunks():
        entity = str(chunk.entity_path)
        rb = chunk.to_record_batch()
        if not chunk.is_static and "sim_time" in rb.schema.names:
            t = rb.column("sim_time").cast(pa.int64())
            if limit is not None and int(pc.max(t).as_py()) > limit:
                rb = rb.filter(pc.less_equal(t, limit))
                if rb.num_rows == 0:
                    continue
                t = rb.column("sim_time").cast(pa.int64())
                chunk = Chunk.from_record_batch(rb, index=["sim_time", "step"], entity_path=entity)
            last, timed = max(last, int(pc.max(t).as_py())), True
        chunks.extend(chunk if isinstance(chunk, list) else [chunk])
        if recording_id is None and entity == "/__properties/run":
            recording_id = rb.column("run_id").to_pylist()[0][0]
    if not timed:
        raise UserError(f"{rrd}: no step logged" + ("" if at_s is None else f" up to sim time {at_s} s"))
    ranges = {}
    for key, _, _ in PLOTS:
        steps, values = read_rrd_scalars(rrd, f"/plots/{key}")
        finite = values[np.isfinite(values)]
        if finite.size:
            ranges[key] = plot_range(float(finite.min()), float(finite.max()))
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)
    rec.save(str(out), default_blueprint=blueprint(ranges))
    rec.send_chunks(chunks)
    rec.flush()
    rec.disconnect()
    return last


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def _headless_viewer(exe: str, size: str, home: Path) -> Iterator[object]:
    """A headless rerun viewer of our own on a free local port, with ``home`` as its HOME (its
    saved settings land there); always ended on the way out."""
    import rerun as rr

    port = _free_port()
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home), "XDG_DATA_HOME": str(home),
           "XDG_CACHE_HOME": str(home), "XDG_RUNTIME_DIR": str(home), "RUST_LOG": "error"}
    log = home / "viewer.log"   # a file, not a pipe: a full pipe would stall the viewer
    with log.open("w") as out:
        # its own process group: ``rerun`` on PATH is pip's wrapper script, which runs the viewer
        # binary as its child; ending only the wrapper would leave the viewer running
        proc = subprocess.Popen([exe, "--headless", "--port", str(port), "--hide-welcome-screen",
                                 "--window-size", size], env=env, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                lines = [ln for ln in log.read_text(errors="replace").splitlines() if "rror" in ln or "panic" in ln]
                raise UserError(f"the headless rerun viewer ended at start (exit {proc.returncode}): "
                                f"{lines[-1] if lines else 'no message'}; without a GPU install Mesa's CPU "
                                "Vulkan driver (Debian: apt-get install -y mesa-vulkan-drivers)")
            try:
                viewer = rr.Viewer.connect(f"rerun+http://127.0.0.1:{port}/relay")
                viewer.get_state()
                break
            except Exception:  # noqa: BLE001 -- not listening yet: rerun raises its own error types
                if time.monotonic() > deadline:
                    raise UserError(f"the headless rerun viewer did not answer within {START_TIMEOUT_S:.0f} s") \
                        from None
                time.sleep(0.1)
        yield viewer
    finally:
        if hasattr(os, "killpg"):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)   # the wrapper and the viewer
        else:
            proc.kill()
        proc.wait()


def _wait_loaded(viewer, last_ns: int) -> None:
    """Wait until the viewer holds the copy's rows up to ``last_ns`` on ``sim_time``."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        for rec in viewer.get_state().recordings:
            if any(t.name == "sim_time" and t.end is not None and t.end >= last_ns for t in rec.timelines):
                return
        time.sleep(0.1)
    raise UserError(f"the headless rerun viewer did not load the recording within {TIMEOUT_S:.0f} s")


def screenshot(rrd: Path, png: Path, at_s: float | None = None, size: str = DEFAULT_SIZE) -> float:
    """Render ``rrd`` at sim time ``at_s`` (None: the end) into ``png``, ``size`` pixels ("WxH");
    returns the time drawn [s].  Raises :class:`UserError` with the reason if rerun cannot render here."""
    exe = shutil.which("rerun")
    if exe is None:
        raise UserError("the rerun viewer is not on PATH (pip install rerun-sdk)")
    png = Path(png).resolve()
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="stewart-shot-") as tmp:
        copy = Path(tmp) / "view.rrd"
        last_ns = _cut_copy(Path(rrd), copy, at_s)
        home = Path(tmp) / "home"
        home.mkdir()
        with _headless_viewer(exe, size, home) as viewer:
            try:
                viewer.set_settings({"show_notification_toasts": False, "check_for_updates_on_startup": False})
                viewer.open(str(copy))
                _wait_loaded(viewer, last_ns)
                viewer.set_time("sim_time", duration=np.timedelta64(last_ns, "ns"), play_state="paused")
                image = viewer.take_screenshot()
            except UserError:
                raise
            except Exception as exc:  # noqa: BLE001 -- rerun's viewer-control errors have no public type
                raise UserError(f"rerun could not render the screenshot: {described(exc)}") from None
    if not image.startswith(b"\x89PNG"):
        raise UserError("rerun could not render the screenshot: the viewer returned no PNG")
    png.write_bytes(image)
    return last_ns / 1e9
