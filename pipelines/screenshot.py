"""``stewart view RUN --screenshot FILE.png [--at T]``: a picture of a run in rerun's viewer, headless.

How: a temporary copy of the recording, cut after sim time T (every chunk's rows with ``sim_time``
<= T; static data and properties kept), with the run's blueprint (rerun_sink.blueprint, the plot
ranges read back from the recording) set to follow the end of the data, so the time cursor sits
at T; then ``rerun COPY --headless --screenshot-to FILE.png --window-size WxH``.

Software rendering (no GPU, no display): rerun's headless viewer draws through wgpu, which finds
Mesa's CPU Vulkan driver (lavapipe/llvmpipe) -- on Debian ``apt-get install -y mesa-vulkan-drivers``;
no X server is needed.  It warns "Software rasterizer detected", which is expected.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .errors import UserError

#: Longest a headless screenshot may take [s] (software rendering of a 1600x1100 window: ~5-10 s).
TIMEOUT_S = 180.0
DEFAULT_SIZE = "1600x1100"


def _cut_copy(rrd: Path, out: Path, at_s: float | None) -> float:
    """Write to ``out`` the recording of ``rrd`` up to sim time ``at_s`` [s] (None: all) with the
    blueprint following its end.  Returns the sim time [s] of the last row kept."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import rerun as rr
    from rerun.chunk import Chunk, RrdReader

    from .checks import read_rrd_scalars
    from .rerun_sink import APPLICATION_ID, PLOTS, blueprint, plot_range

    limit = None if at_s is None else round(at_s * 1e9)
    chunks, last = [], 0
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
            last = max(last, int(pc.max(t).as_py()))
        chunks.extend(chunk if isinstance(chunk, list) else [chunk])
        if recording_id is None and entity == "/__properties/run":
            recording_id = rb.column("run_id").to_pylist()[0][0]
    if not chunks:
        raise UserError(f"{rrd}: nothing to draw")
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
    return last / 1e9


def screenshot(rrd: Path, png: Path, at_s: float | None = None, size: str = DEFAULT_SIZE) -> float:
    """Render ``rrd`` at sim time ``at_s`` (None: the end) into ``png``; returns the time drawn [s].
    Raises :class:`UserError` with the reason if rerun cannot render here."""
    exe = shutil.which("rerun")
    if exe is None:
        raise UserError("the rerun viewer is not on PATH (pip install rerun-sdk)")
    png = Path(png).resolve()
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="stewart-shot-") as tmp:
        copy = Path(tmp) / "view.rrd"
        drawn = _cut_copy(Path(rrd), copy, at_s)
        env = {**os.environ, "XDG_RUNTIME_DIR": os.environ.get("XDG_RUNTIME_DIR", tmp), "RUST_LOG": "warn"}
        try:
            proc = subprocess.run([exe, str(copy), "--headless", "--screenshot-to", str(png), "--window-size", size],
                                  capture_output=True, text=True, timeout=TIMEOUT_S, env=env)
        except subprocess.TimeoutExpired:
            raise UserError(f"rerun did not finish the screenshot within {TIMEOUT_S:.0f} s") from None
    if proc.returncode != 0 or not png.exists():
        lines = [ln for ln in (proc.stderr + proc.stdout).splitlines() if "ERROR" in ln or "error" in ln]
        raise UserError(f"rerun could not render the screenshot (exit {proc.returncode}): "
                        f"{lines[-1] if lines else 'no message'}; without a GPU install Mesa's CPU Vulkan driver "
                        "(Debian: apt-get install -y mesa-vulkan-drivers)")
    return drawn
