"""rerun recording (.rrd) of a run, with a default blueprint stored in the file.

Timelines: ``sim_time`` (duration: k h in integer nanoseconds for step k, the same value as the
MCAP's log_time minus the run's start time) and ``step`` (sequence, step index k).

Entities:

* ``/world`` (view coordinates right-handed, z up) -- ``/world/base`` base plate and U joints
  (static); ``/world/platform`` the platform's Transform3D per step, with its plate and S joints
  as static children; per leg n = 1..6 the frames of the MCAP's /tf: ``/world/base/leg<n>``
  (Transform3D at the U joint, its rotation per step) with its ``cylinder`` (a solid Cylinders3D,
  thick, coloured by actuator force: blue pulling, grey 0, red pushing; faint at a step whose
  outputs are held) and ``/world/base/leg<n>/leg<n>_rod`` (at the S joint: the leg length along
  z) with its ``rod`` (thin, steel grey; magenta while the leg is outside the stroke), each part
  its own entity (selectable, hideable), telescoping as scene.py describes.
* ``/plots/actuator_force`` [N], ``/plots/leg_length`` [m], ``/plots/leg_rate`` [m/s] -- per
  step one Scalars row of six values (series ``leg 1`` .. ``leg 6``), NaN at a step whose
  outputs are held (the curves break there); ``/plots/status`` -- two values per step: FMU
  status flags, held (1 where the outputs are not the step's own); ``/plots/jacobian_cond``.
* ``/legend`` -- static markdown: the leg colours and this run's force scale.
* ``/world/urdf`` -- static: the platform's URDF through rerun's URDF loader (each link's visual
  in the link's named frame; hidden at first), its fixed joints under ``/tf_static``, and each
  moving link tied to the frame entity of its name (:func:`log_urdf`).
* ``/events`` -- TextLog on every status change, every leg leaving or re-entering its stroke
  (pipelines.leg_events) and every parameter change.

Everything per step goes in with ``send_columns`` (one call per entity), never one ``rr.log`` per
step.  The recording streams into the file (``RecordingStream.save``); :meth:`RerunSink.close`
flushes and disconnects, which writes the file's footer, so ``rerun rrd verify`` accepts the result.

Memory: the footer holds a manifest of every chunk, which the file sink keeps in memory until the
end -- about 2 KB per chunk here, and every ``send_columns`` call is one chunk.  Sending each runner
batch (1 s of sim time, then 22 entities) added ~45 MiB per 1,000,000 steps at 1 kHz, so the sink
gathers the columns of several batches (``WRITE_ROWS`` steps or ``WRITE_SECONDS`` of sim time,
whichever comes first; the converted columns only, float32 where rerun stores float32) and sends
and flushes them together: about 30 chunks per send (the platform, two frames per leg, the parts
at the steps they change, 5 plots, the events).  A log writer
killed with SIGKILL thus loses up to ``WRITE_SECONDS`` of the rrd (the MCAP still flushes every
batch); any other end, and the runner's death, sends the rest.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from . import record as rec
from . import urdf
from .errors import OutputError
from .record import RunInfo, StatusEvent, StepBatch, result_metadata, run_metadata
from .scene import N_LEGS, PlatformDrawing, RunScales, SceneBatch, part_colors

APPLICATION_ID = "stewart_platform"
#: One colour per leg in the plots (matplotlib's tab10).
LEG_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))
#: (output name, its columns, title) of each plot (the list is record.PLOTS)
PLOTS = tuple((name, rec.OUTPUT_COLUMNS[name], title) for name, title in rec.PLOTS)
#: The sink sends what it has gathered once it holds this many steps ...
WRITE_ROWS = 10_000
#: ... or this much sim time [s] (bounds the chunks per second and what a killed writer loses).
WRITE_SECONDS = 10.0
#: Longest wait [s] for rerun to get a flush onto the file.  rerun reports a failed write (full
#: disk, vanished directory) only through its own log and a flush that raises or never returns,
#: so every flush is bounded and its failure becomes an OutputError.
FLUSH_TIMEOUT_S = 30.0
#: Entity of the platform's URDF as rerun's URDF loader logs it: each link's visual in the link's
#: frame (hidden at first in the stored blueprint: the leg parts coloured by force are drawn in
#: the same frames).
URDF_ENTITY = "/world/urdf"
#: Entity of each fixed joint of the URDF (static, ``/tf_static/<joint>``) and of each tie between
#: a URDF link and the rrd's frame entity of the same name (``/tf_static/link_<link>``).
TF_STATIC_ENTITY = "/tf_static"


#: Share of each plot's height the data take (from the bottom); the legend of the six legs sits in
#: the free top-right corner above the curves instead of over them.
PLOT_DATA_SHARE = 0.5


def plot_range(lo: float, hi: float) -> tuple[float, float]:
    """y range of a plot whose data lie in [lo, hi]: the data fill the lower PLOT_DATA_SHARE."""
    span = hi - lo if hi > lo else max(abs(hi), 1.0) * 0.02
    return lo - 0.05 * span, lo + span / PLOT_DATA_SHARE


def blueprint(ranges: dict[str, tuple[float, float]] | None = None,
              collapse_panels: bool = False) -> rrb.Blueprint:
    """3D view of the platform with the colour legend, events and status flags in tabs under it;
    beside it the force, length and rate plots, each with all six legs in its legend (top right).
    ``ranges``: y ranges of the plots (from :class:`~pipelines.scene.RunScales`, widened by
    :func:`plot_range` so the legend sits above the curves)."""
    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop, visible=True)

    def plot(key: str, title: str) -> rrb.TimeSeriesView:
        axis = rrb.ScalarAxis(range=ranges[key], zoom_lock=False) if ranges and key in ranges else None
        return rrb.TimeSeriesView(name=title, origin=f"/plots/{key}", plot_legend=legend, axis_y=axis)

    # the status under the 3D view, always in sight: where the outputs are held the plots break
    # and this says why (flags, held); the events and the colour legend in tabs beside it
    status = rrb.TimeSeriesView(name="Status: flags, held (1) [-]", origin="/plots/status",
                                plot_legend=rrb.PlotLegend(corner=rrb.components.Corner2D.LeftTop, visible=True))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="Platform", origin="/world",
                                  overrides={URDF_ENTITY: rrb.EntityBehavior(visible=False)}),
                rrb.Horizontal(
                    status,
                    rrb.Tabs(rrb.TextLogView(name="Events", origin="/events"),
                             rrb.TextDocumentView(name="Colours", origin="/legend"),
                             rrb.TimeSeriesView(name="Jacobian condition [-]", origin="/plots/jacobian_cond")),
                    column_shares=[1, 1]),
                row_shares=[3, 1],
            ),
            rrb.Vertical(*(plot(key, title) for key, _, title in PLOTS)),
            column_shares=[3, 2],
        ),
        # the side panels start hidden, so each plot is tall enough for its six legend entries
        # (the icons in the top bar bring them back)
        rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"),
        collapse_panels=collapse_panels,
    )


def leg_entities(i: int) -> tuple[str, str]:
    """Entity paths of leg ``i``'s frames (0-based index, leg i + 1): ``leg<n>`` at the U joint (its
    part ``cylinder``) and its child ``leg<n>_rod`` at the S joint (its part ``rod``) -- the
    frames of the MCAP's /tf, under ``/world/base``."""
    name = f"leg{i + 1}"
    return f"/world/base/{name}", f"/world/base/{name}/{name}_rod"


def log_scene_static(r: rr.RecordingStream, d: PlatformDrawing) -> None:
    """The platform's static drawing under ``/world``: the base plate and U joints, the platform
    plate and S joints (in the frame ``/world/platform``), each leg part's radius (solid
    cylinders; lengths, centres and colours come per step, :func:`send_scene`)."""
    r.log("/world/base/plate", rr.Cylinders3D(lengths=[0.03], radii=[d.base_radius], centers=[[0, 0, -0.015]],
                                              colors=[(140, 145, 150)]), static=True)
    labels = [f"b{i + 1}" for i in range(N_LEGS)]
    r.log("/world/base/joints", rr.Points3D(d.base_joints, radii=0.025, colors=(60, 60, 70), labels=labels),
          static=True)
    r.log("/world/platform/plate", rr.Cylinders3D(lengths=[0.03], radii=[d.platform_radius], centers=[[0, 0, 0]],
                                                  colors=[(90, 140, 205, 200)]), static=True)
    r.log("/world/platform/joints", rr.Points3D(d.platform_joints, radii=0.025, colors=(60, 60, 70),
                                                labels=[f"p{i + 1}" for i in range(N_LEGS)]), static=True)
    # each leg's frame at its U joint (the rotation per step) and its two parts, solid
    # cylinders of constant radius (lengths, centres and colours per step)
    for i in range(N_LEGS):
        leg, rod = leg_entities(i)
        r.log(f"{leg}/cylinder", rr.Cylinders3D.from_fields(radii=[d.cylinders[i].radius], fill_mode="solid"),
              static=True)
        r.log(f"{rod}/rod", rr.Cylinders3D.from_fields(radii=[d.rods[i].radius], fill_mode="solid"), static=True)


def send_scene(r: rr.RecordingStream, t: np.ndarray, step: np.ndarray, translation: np.ndarray,
               quaternion: np.ndarray, leg_q: np.ndarray, leg_len: np.ndarray, cyl_len: np.ndarray,
               rod_len: np.ndarray, packed: np.ndarray, base_joints: np.ndarray, last_part: dict) -> None:
    """Send the drawing of n steps (sim times ``t`` as timedelta64[ns], step indexes ``step``):
    the platform's pose (``translation`` (n, 3), ``quaternion`` (n, 4)), each leg's frame
    (``leg_q`` (n, 6, 4) at the U joints ``base_joints`` (6, 3); the rod frame ``leg_len`` (n, 6)
    up its z) and the parts' drawn lengths ``cyl_len``, ``rod_len`` (n, 6) and packed RGBA
    colours ``packed`` (n, 12), each part only where it changed since the row before --
    ``last_part`` remembers the last row sent of each part across calls."""
    n = t.shape[0]
    index = [rr.TimeColumn("sim_time", duration=t), rr.TimeColumn("step", sequence=step)]
    r.send_columns("/world/platform", indexes=index, columns=rr.Transform3D.columns(
        translation=translation, quaternion=quaternion))
    zeros = np.zeros(n, dtype=np.float32)
    for i in range(N_LEGS):
        leg, rod = leg_entities(i)
        # the U joint's translation with every rotation: rerun resolves a transform whole from
        # one row (a static translation beside temporal rotations put every leg at the origin)
        r.send_columns(leg, indexes=index, columns=rr.Transform3D.columns(
            translation=np.broadcast_to(base_joints[i], (n, 3)), quaternion=leg_q[:, i]))
        r.send_columns(rod, indexes=index, columns=rr.Transform3D.columns(
            translation=np.stack([zeros, zeros, leg_len[:, i]], axis=1)))
        # a part's length, centre and colour go in at the steps they change (rerun draws each
        # component's latest value): the lengths change only outside the stroke, the rod's
        # colour at its mark, the cylinder's (8-bit channels of its force) every few steps
        for part, length, sign, color in ((f"{leg}/cylinder", cyl_len[:, i], 1.0, packed[:, i]),
                                          (f"{rod}/rod", rod_len[:, i], -1.0, packed[:, N_LEGS + i])):
            rows = _changed_rows(last_part, part, length, color)
            if rows.size:
                sub = [rr.TimeColumn("sim_time", duration=t[rows]), rr.TimeColumn("step", sequence=step[rows])]
                r.send_columns(part, indexes=sub, columns=rr.Cylinders3D.columns(
                    lengths=length[rows], centers=np.stack([zeros[rows], zeros[rows], sign * length[rows] / 2], 1),
                    **({} if color is None else {"colors": color[rows]})))


def pack_rgba(colors: np.ndarray) -> np.ndarray:
    """(...,) uint32 0xRRGGBBAA of (..., 4) uint8 RGBA colours, as rerun stores a colour."""
    return (colors[..., 0].astype(np.uint32) << 24) | (colors[..., 1].astype(np.uint32) << 16) \
        | (colors[..., 2].astype(np.uint32) << 8) | colors[..., 3].astype(np.uint32)


def _changed_rows(last_part: dict, part: str, length: np.ndarray, color: np.ndarray | None) -> np.ndarray:
    """Rows at which ``part``'s drawn length (or its ``color``) differs from the row before --
    the first row of the run included -- remembering the last row for the next send."""
    # float64 holds a float32 length and a uint32 colour exactly
    values = np.stack([length] if color is None else [length, color], axis=1).astype(np.float64)
    last = last_part.get(part)
    prev = np.concatenate([values[:1] * np.nan if last is None else last[None], values[:-1]])
    last_part[part] = values[-1].copy()
    return np.flatnonzero(np.any(values != prev, axis=1))


def link_frames() -> dict[str, str]:
    """The URDF's links that move, each -> the rrd's frame entity of the same name whose
    Transform3D the sink streams at every step (the MCAP's /tf frames): ``base`` (= ``world``),
    ``platform``, ``leg<n>`` (the U joint's two revolutes together), ``leg<n>_rod`` (the piston)."""
    out = {"base": "/world/base", "platform": "/world/platform"}
    for i in range(N_LEGS):
        leg, rod = leg_entities(i)
        out[f"leg{i + 1}"], out[f"leg{i + 1}_rod"] = leg, rod
    return out


def log_urdf(r: rr.RecordingStream, text: str) -> None:
    """Log the URDF ``text`` into ``r`` through rerun's URDF support: its links' geometry under
    :data:`URDF_ENTITY`, each visual in its link's named frame, and its fixed joints (``u<n>`` on
    the base, ``s<n>`` on the platform) under :data:`TF_STATIC_ENTITY`.  Each moving link's frame
    is tied (identity, static) to the frame entity of the same name, so the transforms the sink
    streams at every step move the URDF too: a named frame takes the transform of a relation
    logged once, where per-step transforms between named frames would need the frame names in
    every row (24 URDF joints a step with their names took the writer from 6.0 to 11.4 us a step)."""
    chunks, fixed = _urdf_records(text)
    r.send_chunks(chunks)
    for name, transform in fixed:
        r.log(f"{TF_STATIC_ENTITY}/{name}", transform, static=True)
    for link, entity in link_frames().items():
        r.log(f"{TF_STATIC_ENTITY}/link_{link}", rr.Transform3D(parent_frame=f"tf#{entity}", child_frame=link),
              static=True)


@functools.lru_cache(maxsize=4)
def _urdf_records(text: str) -> tuple[list, list]:
    """(the chunks of rerun's URDF loader for ``text`` without the moving joints' reference
    transforms, [(fixed joint, its Transform3D)]): parsed once per URDF and log-writer process
    (~6 ms), which serves one run after another."""
    with tempfile.TemporaryDirectory(prefix="stewart_urdf_") as tmp:
        path = Path(tmp) / urdf.ROBOT_DESCRIPTION_ATTACHMENT
        path.write_text(text)
        tree = rr.urdf.UrdfTree.from_file_path(path, entity_path_prefix=URDF_ENTITY)
        chunks = tree.stream(include_joint_transforms=False).to_chunks()
    return chunks, [(j.name, j.compute_transform(0.0)) for j in tree.joints() if j.joint_type == "fixed"]


def colour_legend(scale_n: float) -> str:
    """Markdown explaining the leg colours of a run whose scale is ``scale_n`` [N]."""
    return (f"**Leg colours** (scale from this run, symmetric about 0): the cylinder (thick, from the U joint) "
            f"is coloured by its actuator force on a diverging map -- blue = pulling -{scale_n:g} N, "
            f"grey = 0 N, red = pushing +{scale_n:g} N (saturated beyond).  The rod (thin, from the S joint) "
            "is steel grey, **magenta** while the leg is outside the stroke.  Where the FMU holds its outputs "
            "(no valid ones for the commanded pose, drawn as commanded) the cylinders are **faint**: their colour "
            "is the held force, and the plots break.")


class RerunSink:
    """Writes one run to ``path`` (.rrd)."""

    name = "rrd"

    def __init__(self, path: Path, drawing: PlatformDrawing, scales: RunScales, run_id: str):
        self.path = Path(path)
        self.run_id = run_id
        self.drawing = drawing
        self.scales = scales
        self.force_scale = scales.force_N
        self._base_joints = drawing.base_joints.astype(np.float32)    # b_i: the leg frames' origins
        self._rec: rr.RecordingStream | None = None
        self._pending: list[tuple[np.ndarray, ...]] = []
        self._pending_events: list[StatusEvent] = []
        self._pending_rows = 0
        self._pending_start: float | None = None
        self._unflushed = 0      # steps sent but not yet flushed
        self._last_part: dict[str, np.ndarray] = {}   # entity -> its drawn length (colour) last sent
        #: steps sent and flushed to the file (what the rrd holds for sure)
        self.steps_written = 0

    def prepare(self) -> None:
        """Create the file and write what needs no run info: the blueprint and the static scene
        (~8 ms, done while the runner loads the FMU)."""
        try:
            # fail early and clearly: rerun's file sink reports an unwritable path only in its log
            self.path.touch()
        except OSError as exc:
            raise OutputError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        # no automatic properties: the start time is the run's, sent in open
        r = rr.RecordingStream(APPLICATION_ID, recording_id=self.run_id, send_properties=False)
        try:
            r.save(str(self.path), default_blueprint=blueprint(
                {k: plot_range(*v) for k, v in self.scales.plot_ranges.items()}))
        except RuntimeError as exc:   # what rerun raises when it cannot write the file's start
            raise OutputError(f"cannot write {self.path}: rerun: {exc}") from None
        self._rec = r
        self._log_static()

    def open(self, info: RunInfo) -> None:
        """The run's name, start time and metadata (after :meth:`prepare`)."""
        self.info = info
        r = self._rec
        if r is None:
            raise OutputError(f"{self.path}: not prepared")
        r.send_recording_name(f"{info.trajectory.get('kind', 'run')} on {info.platform} ({info.run_id})")
        r.send_recording_start_time_nanos(info.start_ns)   # the run's one start time, as in the MCAP
        # the same fields as the MCAP's stewart.run metadata (JSON texts; no attachments here)
        r.send_property("run", rr.AnyValues(**run_metadata(info)))
        if info.robot_description:
            log_urdf(r, info.robot_description)

    def _log_static(self) -> None:
        r, d = self._rec, self.drawing
        assert r is not None
        r.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        r.log("/legend", rr.TextDocument(colour_legend(self.force_scale), media_type="text/markdown"), static=True)
        log_scene_static(r, d)
        legs = [f"leg {i + 1}" for i in range(N_LEGS)]
        for key, _, _ in PLOTS:     # one entity per quantity, six series (one per leg)
            r.log(f"/plots/{key}", rr.SeriesLines(names=legs, colors=LEG_COLORS), static=True)
        r.log("/plots/status", rr.SeriesLines(names=["status flags", "held (1)"],
                                              colors=[(200, 60, 60), (240, 170, 0)]), static=True)
        r.log("/plots/jacobian_cond", rr.SeriesLines(names=["Jacobian condition"], colors=[(80, 80, 200)]),
              static=True)

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        """Convert ``batch`` to rerun's columns and gather them; send once enough has gathered."""
        if self._rec is None or batch.n == 0:
            return
        n = batch.n
        # cylinders coloured by force (faint where the outputs are held), rods steel grey
        # (magenta outside the stroke), as packed RGBA
        packed = pack_rgba(part_colors(batch.outputs[:, rec.FORCE], self.force_scale, batch.valid,
                                       scene.out_of_stroke))
        # the plotted outputs of a held step are not its pose's: left out (NaN), so each curve
        # breaks where the FMU held its outputs instead of drawing a flat line beside the pose
        plotted = np.concatenate([batch.outputs[:, sl] for _, sl, _ in PLOTS], axis=1)
        plotted[~batch.valid] = np.nan
        scalars = np.concatenate([plotted, batch.status.astype(np.float64)[:, None],
                                  (~batch.valid).astype(np.float64)[:, None], batch.outputs[:, [rec.COND]]], axis=1)
        sim_ns = self.info.sim_ns(batch.step).view("timedelta64[ns]")   # exact: rerun takes ns as they are
        # the leg frames (base -> leg<i>: rotation; leg<i> -> leg<i>_rod: the leg length along z)
        # and each part's drawn length, float32 as rerun stores them
        self._pending.append((sim_ns, batch.step.copy(), scene.platform_translation.astype(np.float32),
                              scene.platform_quaternion.astype(np.float32), scalars,
                              scene.leg_quaternion.astype(np.float32), scene.leg_length.astype(np.float32),
                              scene.cylinder_length.astype(np.float32), scene.rod_length.astype(np.float32), packed))
        self._pending_events.extend(events)
        self._pending_rows += n
        if self._pending_start is None:
            self._pending_start = float(batch.t[0])
        if self._pending_rows >= WRITE_ROWS or float(batch.t[-1]) - self._pending_start >= WRITE_SECONDS - 1e-9:
            self._send()
        elif self.info.n_steps - int(batch.step[-1]) - 1 <= n:
            # one batch to go: send what has gathered now (no flush), so that rerun encodes it
            # while the runner steps the last batch; the end of the run then sends only that one
            self._send(flush=False)

    def _send(self, flush: bool = True) -> None:
        """Send the gathered columns (one chunk per entity) and, with ``flush``, flush the stream
        to the file."""
        r = self._rec
        pending, events = self._pending, self._pending_events
        self._pending, self._pending_events, self._pending_rows, self._pending_start = [], [], 0, None
        if r is None or not pending:
            return
        t, step, translation, quaternion, scalars, leg_q, leg_len, cyl_len, rod_len, packed = (
            np.concatenate(cols) if len(pending) > 1 else cols[0] for cols in zip(*pending, strict=True))
        del pending
        n = t.shape[0]
        index = [rr.TimeColumn("sim_time", duration=t), rr.TimeColumn("step", sequence=step)]
        send_scene(r, t, step, translation, quaternion, leg_q, leg_len, cyl_len, rod_len, packed,
                   self._base_joints, self._last_part)
        col = 0
        for key, _, _ in PLOTS:
            r.send_columns(f"/plots/{key}", indexes=index,
                           columns=rr.Scalars.columns(scalars=scalars[:, col:col + N_LEGS].reshape(-1))
                           .partition(np.full(n, N_LEGS)))
            col += N_LEGS
        r.send_columns("/plots/status", indexes=index,
                       columns=rr.Scalars.columns(scalars=scalars[:, col:col + 2].reshape(-1)).partition(np.full(n, 2)))
        r.send_columns("/plots/jacobian_cond", indexes=index, columns=rr.Scalars.columns(scalars=scalars[:, col + 2]))
        if events:
            ev_ns = self.info.sim_ns(np.array([e.step for e in events], dtype=np.int64))
            ev_index = [rr.TimeColumn("sim_time", duration=ev_ns.view("timedelta64[ns]")),
                        rr.TimeColumn("step", sequence=[e.step for e in events])]
            r.send_columns("/events", indexes=ev_index, columns=rr.TextLog.columns(
                text=[e.text for e in events],
                level=[e.level for e in events]))
        self._unflushed += n
        if flush:
            self._flush(r)

    def _flush(self, r: rr.RecordingStream) -> None:
        """Flush the stream to the file; the steps sent so far then count as written."""
        try:
            r.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:   # what rerun raises when its file writer failed or timed out
            why = "is the disk full or the directory gone?" if self.path.parent.exists() else "the directory is gone"
            raise OutputError(f"writing {self.path} failed: rerun: {exc} ({why})") from None
        self.steps_written += self._unflushed
        self._unflushed = 0

    def close(self, result: dict | None = None) -> None:
        """Flush and disconnect (writes the file's footer).  Idempotent."""
        r = self._rec
        if r is None:
            return
        try:
            try:
                self._send()      # what has gathered since the last send
            finally:
                self._rec = None
            if result is not None:
                r.send_property("result", rr.AnyValues(**result_metadata(result)))
            self._flush(r)
        finally:
            r.disconnect()
