"""``stewart view RUN --screenshot FILE.png [--at T]``: a picture of a run in rerun's viewer, headless.

How: a temporary copy of the recording, cut after sim time T (every chunk's rows with ``sim_time``
<= T; static data and properties kept), with the run's blueprint (rerun_sink.blueprint, the plot
ranges read back from the recording); a headless rerun viewer (``rerun --headless --port P``) of
our own, driven through rerun's viewer-control API (``rerun.Viewer``): open the copy, turn the
notification toasts off, put the time cursor at T (paused), take the screenshot, quit.  (rerun 0.47
dropped the blueprint's ``play_state``, and ``--screenshot-to`` starts playing from the beginning,
so the cursor cannot be placed without that API.)  The viewer runs with a temporary HOME and
TMPDIR: the settings and scratch files it saves stay out of the user's own.  Nothing outlives the
command: the viewer binary is started directly (not through rerun's wrapper script) and the kernel
kills it if ``stewart`` dies (Linux ``PR_SET_PDEATHSIG``); SIGTERM ends the command like Ctrl-C
(exit 130, files removed); the temporary directory is named with the pid, so the next screenshot
removes the one a SIGKILL left.

Software rendering (no GPU, no display): rerun's headless viewer draws through wgpu, which finds
Mesa's CPU Vulkan driver (lavapipe/llvmpipe) -- on Debian ``apt-get install -y mesa-vulkan-drivers``;
no X server is needed.  It warns "Software rasterizer detected", which is expected.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import UserError, described
from .tempdirs import owned_prefix, remove_stale

#: Longest a headless screenshot may take [s] (software rendering of a 1600x1100 window: ~1-5 s).
TIMEOUT_S = 180.0
#: Longest the headless viewer may take to answer its first request [s].
START_TIMEOUT_S = 30.0
DEFAULT_SIZE = "1600x1100"
#: Prefix of the temporary directory (under $TMPDIR, with the pid: see pipelines.tempdirs).
TMP_PREFIX = "stewart_shot_"
#: Identical screenshots in a row that mean the viewer's picture has settled (it took 3-4
#: frames after loading: legends, camera, transforms; see _settled_screenshot).
SETTLED_FRAMES = 3
#: Recording property written last into the screenshot's copy: once the viewer holds it, it holds
#: every row of the copy (its value is their count).
COMPLETE_PROPERTY = "screenshot_copy"


def _cut_copy(rrd: Path, out: Path, at_s: float | None) -> int:
    """Write to ``out`` the recording of ``rrd`` up to sim time ``at_s`` [s] (None: all) with the
    run's blueprint.  Returns the sim time [ns] of the last row kept."""
    import rerun as rr

    from .rerun_sink import APPLICATION_ID, blueprint
    from .system_log import system_blueprint

    if at_s is not None and not (np.isfinite(at_s) and at_s >= 0):
        raise UserError(f"--at must be a sim time >= 0 [s], got {at_s}")
    # a time past any int64 nanosecond count (--at 1e308) is past the end: the whole run, as any T > end
    limit = None if at_s is None or at_s * 1e9 >= 2.0**63 else round(at_s * 1e9)
    try:
        chunks, last, recording_id, ranges, system = _read_cut(rrd, limit)
    except Exception as exc:  # noqa: BLE001 -- a damaged file makes the rrd reader raise anything
        raise UserError(f"{rrd}: not a readable rrd ({described(exc)}; `stewart check` says more)") from None
    if last is None:
        raise UserError(f"{rrd}: no step logged" + ("" if at_s is None else f" up to sim time {at_s} s"))
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)
    rec.save(str(out), default_blueprint=system_blueprint(ranges) if system else blueprint(ranges))
    rec.send_chunks(chunks)
    # the copy's last record: the viewer ingests a file in order, so once it holds this property
    # it holds every row before it (see _wait_loaded)
    rec.send_property(COMPLETE_PROPERTY, rr.AnyValues(rows=sum(c.num_rows for c in chunks)))
    rec.flush()
    rec.disconnect()
    return last


def _read_cut(rrd: Path, limit: int | None) -> tuple[list, int | None, str | None, dict, bool]:
    """(chunks of ``rrd`` cut after sim time ``limit`` [ns], the last sim time kept (None: no
    step), the run's recording id, the plot ranges of the whole run, whether it is a system run's
    (pipelines/system_log.py: its own layout))."""
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import Chunk, RrdReader

    from .checks import read_rrd_scalars
    from .rerun_sink import PLOTS, plot_range
    from .system_log import PLOTS as SYSTEM_PLOTS
    from .system_log import TAB_PLOTS, system_property

    chunks, last, timed, system = [], 0, False, False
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
        system |= entity == f"/__properties/{system_property()}"
    ranges = {}
    for key, *_ in (SYSTEM_PLOTS + TAB_PLOTS + (("status",),) if system else PLOTS):
        steps, values = read_rrd_scalars(rrd, f"/plots/{key}")
        finite = values[np.isfinite(values)]
        if finite.size:
            ranges[key] = plot_range(float(finite.min()), float(finite.max()))
    return chunks, (last if timed else None), recording_id, ranges, system


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _viewer_exe() -> str:
    """The rerun viewer binary itself, rerun-sdk's ``rerun_cli/rerun`` (:mod:`pipelines.tools`:
    ``rerun`` on PATH may be a wrapper that runs the binary as its child, so the binary would not
    get the death signal asked for below)."""
    from .tools import rerun_exe

    return rerun_exe()


def _die_with_parent() -> None:
    """In the viewer's child process before exec (Linux): SIGKILL it when ``stewart`` dies, however
    it dies (a headless viewer holds ~300 MB; nothing else would end it after a SIGKILL)."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)   # PR_SET_PDEATHSIG = 1


@contextlib.contextmanager
def _headless_viewer(exe: str, size: str, home: Path) -> Iterator[object]:
    """A headless rerun viewer of our own on a free local port, with ``home`` as its HOME (its
    saved settings land there); always ended on the way out, and killed by the kernel if this
    process dies first."""
    import rerun as rr

    port = _free_port()
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home), "XDG_DATA_HOME": str(home),
           "XDG_CACHE_HOME": str(home), "XDG_RUNTIME_DIR": str(home), "TMPDIR": str(home), "RUST_LOG": "error"}
    log = home / "viewer.log"   # a file, not a pipe: a full pipe would stall the viewer
    with log.open("w") as out:
        # its own process group: ``rerun`` on PATH is pip's wrapper script, which runs the viewer
        # binary as its child; ending only the wrapper would leave the viewer running
        proc = subprocess.Popen([exe, "--headless", "--port", str(port), "--hide-welcome-screen",
                                 "--window-size", size], env=env, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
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
    """Wait until the viewer holds the whole copy: its timeline reaches ``last_ns`` on ``sim_time``
    and its last record, the :data:`COMPLETE_PROPERTY` written after every chunk, has arrived.
    (``Viewer.open`` answers once loading has begun, with part of the rows in; the timeline's end
    alone is reached by the first chunk of the last send, before the legs and plots of that time.)"""
    deadline = time.monotonic() + TIMEOUT_S
    marker = f"/__properties/{COMPLETE_PROPERTY}"
    while time.monotonic() < deadline:
        state = viewer.get_state()
        for rec in state.recordings:
            if not any(t.name == "sim_time" and t.end is not None and t.end >= last_ns for t in rec.timelines):
                continue
            schema = viewer.get_recording_schema(rec.store_id, entity_path=marker, paths_only=True)
            if not state.loading and any(e.entity_path == marker for e in schema.entities):
                return
        time.sleep(0.05)
    raise UserError(f"the headless rerun viewer did not load the recording within {TIMEOUT_S:.0f} s")


def _settled_screenshot(viewer) -> bytes:
    """The viewer's picture once it has settled: screenshots until :data:`SETTLED_FRAMES` in a row
    are identical.  With every row loaded the viewer still needs a few frames to draw them as they
    are: the plot legends appear in the second or third frame, the 3D view fits its camera to the
    scene, the platform's transform resolves (a first frame drew it at the origin)."""
    deadline = time.monotonic() + TIMEOUT_S
    last, same = b"", 0
    while time.monotonic() < deadline:
        image = viewer.take_screenshot()
        same = same + 1 if image == last else 1
        if same >= SETTLED_FRAMES:
            return image
        last = image
    raise UserError(f"the headless rerun viewer's picture did not settle within {TIMEOUT_S:.0f} s")


def screenshot(rrd: Path, png: Path, at_s: float | None = None, size: str = DEFAULT_SIZE) -> float:
    """Render ``rrd`` at sim time ``at_s`` (None: the end) into ``png``, ``size`` pixels ("WxH");
    returns the time drawn [s].  Raises :class:`UserError` with the reason if rerun cannot render here."""
    exe = _viewer_exe()
    png = _writable_png(Path(png))
    remove_stale(TMP_PREFIX)          # of screenshots that were killed (they cannot clean up)
    with _sigterm_interrupts(), tempfile.TemporaryDirectory(prefix=owned_prefix(TMP_PREFIX)) as tmp:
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
                # without the viewer's top bar: its back arrow is lit or not depending on when the
                # viewer took the recording into its history (1 in 10 pictures differed there),
                # and its badges (software rasterizer, Docker) say nothing about the run
                viewer.run_command("ui.toggle_top_panel")
                image = _settled_screenshot(viewer)
            except UserError:
                raise
            except Exception as exc:  # noqa: BLE001 -- rerun's viewer-control errors have no public type
                raise UserError(f"rerun could not render the screenshot: {described(exc)}") from None
    if not image.startswith(b"\x89PNG"):
        raise UserError("rerun could not render the screenshot: the viewer returned no PNG")
    try:
        png.write_bytes(image)
    except OSError as exc:                   # the disk filled up or the directory went away meanwhile
        png.unlink(missing_ok=True)
        raise UserError(f"{png}: cannot write the PNG ({exc.strerror or exc})") from None
    return last_ns / 1e9


def _writable_png(png: Path) -> Path:
    """``png`` made absolute, once it is known that a file can be written there (checked before the
    viewer starts, which takes seconds); an earlier PNG of that name is removed."""
    png = png.resolve()
    if png.is_dir():
        raise UserError(f"{png}: is a directory (give the PNG's file name)")
    if not png.parent.is_dir():
        raise UserError(f"{png}: no such directory {png.parent}")
    try:
        png.unlink(missing_ok=True)
        with open(png, "wb"):
            pass
        png.unlink()
    except OSError as exc:                   # no permission, a read-only or pseudo file system (/proc)
        raise UserError(f"{png}: cannot write the PNG there ({exc.strerror or exc})") from None
    return png


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM ends the screenshot as Ctrl-C does (KeyboardInterrupt: the viewer ended, the
    temporary files removed, exit 130) instead of killing the process in its tracks."""
    def interrupt(_signum, _frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:                       # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
