"""The logs of a system run (the closed loop of issue 23: pose source, inverse FMU, controller,
plant): ``write_system_logs(result, outdir)`` writes run.mcap, run.rrd and summary.json of a
``systems.result.SystemResult`` (/work/notes/system_contract.md), as ``stewart run`` does for a run.

What they show, at every communication point k (sim time t_k = the result's ``time_s``, exactly
in integer ns; the MCAP's log time is the writing's start + t_k, the rrd's ``sim_time`` t_k and
its ``step`` k):

* two platforms in the 3D view: the plant's, solid, with its legs coloured by the applied force
  (the run's drawing, pipelines/scene.py; faint where the plant's status is not 0), and the
  commanded (reference) pose as a ghost (an amber outline of the plate with its S joints);
* the actuator force split per leg into feedforward and feedback (and their sum), the leg lengths
  commanded and measured, the tracking errors (position [mm], angle [deg], the result's own
  definitions), the status of both FMUs.

run.mcap: ``/tf`` (world -> base once; per point world -> platform, base -> leg<n>, leg<n> ->
leg<n>_rod of the plant, world -> platform_ref of the command), ``/scene`` (the plates, the legs
and the ghost, every ``SCENE_PERIOD_S`` and where a drawn part changes), ``/system/poses``
(stewart.SystemPoses), ``/system/legs`` (stewart.SystemLegs: ``leg1`` .. ``leg6``, each its lengths
commanded and measured and its force split), ``/status`` (stewart.SystemStatus,
one per point: ``stewart check`` counts them), ``/events`` (each status change of either FMU),
``/robot_description`` and the attachment ``platform.urdf``; metadata ``stewart.system``.
run.rrd: the run's entities for the plant (rerun_sink: ``/world/platform``, ``/world/base/leg<n>``
and their parts, the URDF), ``/world/reference`` (the ghost), the plots ``/plots/force_feedforward``,
``/plots/force_feedback``, ``/plots/force_total``, ``/plots/leg_length``, ``/plots/tracking``,
``/plots/status`` (inverse, plant), ``/events``; recording property ``system``.
summary.json: ``kind`` = "system", the run's facts, ``tracking`` (the result's figures), per leg
the peak forces, and the status segments.
"""

from __future__ import annotations

import hashlib
import json
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from . import record as rec
from . import schemas, urdf
from .errors import OutputError
from .scene import N_LEGS, PlatformDrawing, part_colors, scene_batch

#: Kind of run directory written here (summary.json's ``kind``, the MCAP metadata's and the rrd's).
KIND = "system"
#: Name of the MCAP metadata record and of the rrd's recording property of a system run.
METADATA = "stewart.system"
#: Sim time between whole SceneUpdates [s] (as the runner's MCAP: Foxglove keeps the latest).
SCENE_PERIOD_S = 0.1
#: Colour (RGBA, 0-255) of the commanded pose's ghost: an amber outline of the platform plate and
#: its S joints, off the force map and the plant's blue, seen through the plant where they overlap.
GHOST_RGBA = (255, 190, 40, 200)
#: The rrd's plots: (entity under /plots, title, series names).
PLOTS = (("force_feedforward", "Feedforward force [N]", tuple(f"leg {n}" for n in range(1, N_LEGS + 1))),
         ("force_feedback", "Feedback force [N]", tuple(f"leg {n}" for n in range(1, N_LEGS + 1))),
         ("tracking", "Tracking error: position [mm], angle [deg]", ("position [mm]", "angle [deg]")))
#: Plots in the tabs under the 3D view: (entity, title, series names).
TAB_PLOTS = (("force_total", "Applied force [N]", tuple(f"leg {n}" for n in range(1, N_LEGS + 1))),
             ("leg_length", "Leg length: commanded (ref), plant [m]",
              tuple(f"leg {n} ref" for n in range(1, N_LEGS + 1)) + tuple(f"leg {n}" for n in range(1, N_LEGS + 1))))
STATUS_SERIES = ("inverse FMU status", "plant status")


def write_system_logs(result: Any, outdir: Path, start_ns: int | None = None) -> dict[str, Path]:
    """Write run.mcap, run.rrd and summary.json of the system run ``result`` (a SystemResult)
    into ``outdir`` (created if missing); ``start_ns``: the run's start [Unix ns] (default: now).
    Returns {"mcap", "rrd", "summary"} -> path.  Raises :class:`OutputError` (one line) when a
    file cannot be written."""
    outdir = Path(outdir)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {outdir}: {exc.strerror or exc}") from None
    log = SystemLog(result, int(time.time_ns() if start_ns is None else start_ns))
    files = {"mcap": outdir / "run.mcap", "rrd": outdir / "run.rrd", "summary": outdir / "summary.json"}
    log.write_mcap(files["mcap"])
    log.write_rrd(files["rrd"])
    try:
        files["summary"].write_text(json.dumps(log.summary(files), indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write {files['summary']}: {exc.strerror or exc}") from None
    return files


class SystemLog:
    """The per-point arrays of a system run, ready for both files (computed once)."""

    def __init__(self, result: Any, start_ns: int):
        self.result = r = result
        self.start_ns = start_ns
        self.n = n = int(np.asarray(r.time_s).shape[0])
        self.step = np.arange(n, dtype=np.int64)
        self.sim_ns = np.rint(np.asarray(r.time_s, dtype=float) * 1e9).astype(np.int64)
        self.drawing = PlatformDrawing.of(r.platform)
        self.plant = scene_batch(self.drawing, np.asarray(r.pose_plant, float))
        self.ref = scene_batch(self.drawing, np.asarray(r.pose_ref, float))
        self.position_error_mm = np.asarray(r.position_error_m, float) * 1e3
        self.angle_error_deg = np.degrees(np.asarray(r.angle_error_rad, float))
        total = np.asarray(r.force_total, float)
        finite = np.abs(total[np.isfinite(total)])
        peak = float(finite.max()) if finite.size else 0.0
        # the colour scale from the run, rounded up to two significant digits (as scene.run_scales)
        unit = 10.0 ** (np.floor(np.log10(peak)) - 1) if peak > 0 else 1.0
        self.force_scale = float(np.ceil(peak / unit - 1e-9) * unit) if peak > 0 else 1000.0
        self.plant_ok = np.asarray(r.status_plant) == 0
        self.colors = part_colors(total, self.force_scale, self.plant_ok, self.plant.out_of_stroke)
        self.urdf = urdf.urdf(r.platform)
        self.events = _status_events(self)

    # ---------------------------------------------------------------------------------------
    def metadata(self) -> dict[str, str]:
        """The run's facts as texts (JSON where structured): the MCAP's stewart.system metadata and
        the rrd's ``system`` property."""
        r = self.result
        utc = datetime.fromtimestamp(self.start_ns / 1e9, tz=UTC).isoformat(timespec="microseconds")
        return {"kind": KIND, "engine": str(r.engine), "step_size_s": repr(float(r.step_s)),
                "system_file": Path(str(r.system_file)).name if Path(str(r.system_file)).is_absolute()
                else str(r.system_file),
                "fmus": json.dumps({k: Path(str(v)).name for k, v in dict(r.fmu_paths).items()}, sort_keys=True),
                "platform": str(r.platform.name), "points": str(self.n), "start_time_ns": str(self.start_ns),
                "start_time_utc": utc, "force_color_scale_N": repr(self.force_scale),
                "parameters": json.dumps(getattr(r, "parameters", {}) or {}, sort_keys=True, default=float),
                "message": str(getattr(r, "message", "") or ""),
                "attachments": json.dumps({urdf.ROBOT_DESCRIPTION_ATTACHMENT:
                                           hashlib.sha256(self.urdf.encode()).hexdigest()})}

    def summary(self, files: dict[str, Path]) -> dict:
        r = self.result
        meta = self.metadata()
        legs = []
        for i in range(N_LEGS):
            row = {"leg": i + 1}
            for key, values in (("feedforward", r.force_feedforward), ("feedback", r.force_feedback),
                                ("total", r.force_total)):
                v = np.asarray(values, float)[:, i]
                k = int(np.nanargmax(np.abs(v))) if np.isfinite(v).any() else 0
                row[f"peak_{key}_N"] = float(v[k])
                row[f"t_peak_{key}_s"] = float(np.asarray(r.time_s)[k])
                row[f"rms_{key}_N"] = float(np.sqrt(np.nanmean(v ** 2)))
            lengths = np.asarray(r.leg_length_plant, float)[:, i]
            row["min_length_m"], row["max_length_m"] = float(np.nanmin(lengths)), float(np.nanmax(lengths))
            legs.append(row)
        run = {"kind": KIND, "engine": meta["engine"], "system_file": meta["system_file"],
               "fmus": json.loads(meta["fmus"]), "platform": meta["platform"], "step_size_s": float(r.step_s),
               "start_time_ns": self.start_ns, "start_time_utc": meta["start_time_utc"],
               "steps_done": self.n, "steps_planned": self.n, "steps_logged": {"mcap": self.n, "rrd": self.n},
               "end_time_s": float(np.asarray(r.time_s)[-1]) if self.n else 0.0, "message": meta["message"],
               "files": {k: p.name for k, p in files.items()}}
        segments = r.status_segments() if hasattr(r, "status_segments") else []
        return {"kind": KIND, "run": run, "tracking": dict(r.tracking()), "legs": legs,
                "status": {"steps": self.n,
                           "points_ok": int(np.sum((np.asarray(r.status_inverse) == 0) & self.plant_ok)),
                           "segments": segments, "events": [e.as_dict() for e in self.events]}}

    # ---------------------------------------------------------------------------------------
    def write_mcap(self, path: Path) -> None:
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
        from foxglove_schemas_protobuf.Log_pb2 import Log
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        from .mcap_sink import _constant_transforms, _log_message, foxglove_schema, make_channel, open_writer

        r = self.result
        context, w = open_writer(path, rec.MCAP_COMPRESSIONS[0])
        own = schemas.file_descriptor_set(system=True)
        ch = {"tf": make_channel(context, "/tf", "foxglove.FrameTransforms", foxglove_schema(FrameTransforms)),
              "scene": make_channel(context, "/scene", "foxglove.SceneUpdate", foxglove_schema(SceneUpdate)),
              "poses": make_channel(context, "/system/poses", "stewart.SystemPoses", own),
              "legs": make_channel(context, "/system/legs", "stewart.SystemLegs", own),
              "status": make_channel(context, "/status", "stewart.SystemStatus", own),
              "robot": make_channel(context, "/robot_description", "stewart.RobotDescription",
                                    schemas.file_descriptor_set())}
        events = make_channel(context, "/events", "foxglove.Log", foxglove_schema(Log)) if self.events else None
        cls = {name: schemas.message_class(name) for name in schemas.SYSTEM_MESSAGES}
        robot = schemas.message_class("RobotDescription")(data=self.urdf)
        times = (self.start_ns + self.sim_ns).tolist()
        try:
            w.attach(create_time=self.start_ns, log_time=self.start_ns, name=urdf.ROBOT_DESCRIPTION_ATTACHMENT,
                     media_type="application/xml", data=self.urdf.encode())
            w.write_metadata(METADATA, self.metadata())
            ch["robot"].log(robot.SerializeToString(), self.start_ns)
            scene_at = self._scene_points()
            event_at: dict[int, list] = {}
            for ev in self.events:
                event_at.setdefault(ev.step, []).append(ev)
            for k in range(self.n):
                t = times[k]
                if k == 0:
                    ch["tf"].log(_constant_transforms(t), t)
                ch["tf"].log(self._transforms(k, t).SerializeToString(), t)
                if k in scene_at:
                    ch["scene"].log(self._scene_update(k, t, whole=scene_at[k]).SerializeToString(), t)
                stamp = {"timestamp": {"seconds": t // 1_000_000_000, "nanos": t % 1_000_000_000}}
                ch["poses"].log(cls["SystemPoses"](**stamp, pose_ref=r.pose_ref[k], pose_plant=r.pose_plant[k],
                                                   position_error_mm=self.position_error_mm[k],
                                                   angle_error_deg=self.angle_error_deg[k]).SerializeToString(), t)
                legs = cls["SystemLegs"](**stamp)
                for i, name in enumerate(schemas.LEG_FIELDS):
                    leg = getattr(legs, name)
                    leg.leg_length_ref, leg.leg_length_plant = r.leg_length_ref[k, i], r.leg_length_plant[k, i]
                    leg.feedforward, leg.feedback = r.force_feedforward[k, i], r.force_feedback[k, i]
                    leg.total = r.force_total[k, i]
                ch["legs"].log(legs.SerializeToString(), t)
                ch["status"].log(cls["SystemStatus"](**stamp, status_inverse=int(r.status_inverse[k]),
                                                     status_plant=int(r.status_plant[k])).SerializeToString(), t)
                for ev in event_at.get(k, ()):
                    events.log(_log_message(t, ev), t)
            w.close()
        except RuntimeError as exc:      # what foxglove-sdk raises when a write failed
            raise OutputError(f"writing {path} failed: {exc}") from None

    def _transforms(self, k: int, t_ns: int):
        """/tf of point k: world -> platform (plant), base -> leg<n>, leg<n> -> leg<n>_rod, and
        world -> platform_ref (the command)."""
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        msg = FrameTransforms()

        def add(parent: str, child: str, xyz, q=(0.0, 0.0, 0.0, 1.0)) -> None:
            tf = msg.transforms.add(parent_frame_id=parent, child_frame_id=child)
            tf.timestamp.FromNanoseconds(t_ns)
            tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in xyz)
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = (float(v) for v in q)

        p, g = self.plant, self.ref
        add("world", "platform", p.platform_translation[k], p.platform_quaternion[k])
        for i in range(N_LEGS):
            add("base", f"leg{i + 1}", self.drawing.base_joints[i], p.leg_quaternion[k, i])
            add(f"leg{i + 1}", f"leg{i + 1}_rod", (0.0, 0.0, p.leg_length[k, i]))
        add("world", "platform_ref", g.platform_translation[k], g.platform_quaternion[k])
        return msg

    def _scene_points(self) -> dict[int, bool]:
        """Points with a SceneUpdate: the whole scene every SCENE_PERIOD_S (True), the legs alone
        where a drawn part's length or colour changes between them (False)."""
        out: dict[int, bool] = {}
        shape = np.concatenate([self.plant.cylinder_length, self.plant.rod_length,
                                self.colors.reshape(self.n, -1).astype(float)], axis=1)
        changed = np.flatnonzero(np.any(shape[1:] != shape[:-1], axis=1)) + 1
        for k in changed.tolist():
            out[k] = False
        next_t = 0.0
        for k, t in enumerate(self.sim_ns.tolist()):
            if t >= next_t - 1:
                out[k] = True
                next_t = t + SCENE_PERIOD_S * 1e9
        return out

    def _scene_update(self, k: int, t_ns: int, whole: bool):
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        from .mcap_sink import _cylinder, _entity, _spheres

        upd, d = SceneUpdate(), self.drawing
        stamp = None
        if whole:
            base = _entity(upd, "base", "base", stamp)
            _cylinder(base, -0.015, 2 * d.base_radius, 0.03, (0.55, 0.57, 0.6, 1.0))
            _spheres(base, d.base_joints, (0.25, 0.27, 0.3, 1.0))
            plat = _entity(upd, "platform", "platform", stamp)
            _cylinder(plat, 0.0, 2 * d.platform_radius, 0.03, (0.35, 0.55, 0.8, 0.9))
            _spheres(plat, d.platform_joints, (0.25, 0.27, 0.3, 1.0))
            ghost = _entity(upd, "platform_ref", "platform_ref", stamp)
            ghost_rgba = tuple(c / 255.0 for c in GHOST_RGBA[:3]) + (0.35,)     # Foxglove draws it solid: faint
            _cylinder(ghost, 0.0, 2 * d.platform_radius, 0.03, ghost_rgba)
            _spheres(ghost, d.platform_joints, ghost_rgba)
        colors = self.colors[k] / 255.0
        for i in range(N_LEGS):
            cyl_len, rod_len = float(self.plant.cylinder_length[k, i]), float(self.plant.rod_length[k, i])
            e = _entity(upd, f"leg{i + 1}", f"leg{i + 1}", stamp)
            _cylinder(e, cyl_len / 2, 2 * d.cylinders[i].radius, cyl_len, tuple(colors[i]))
            rod = _entity(upd, f"leg{i + 1}_rod", f"leg{i + 1}_rod", stamp)
            _cylinder(rod, -rod_len / 2, 2 * d.rods[i].radius, rod_len, tuple(colors[N_LEGS + i]))
        for e in upd.entities:
            e.timestamp.FromNanoseconds(t_ns)
        return upd

    # ---------------------------------------------------------------------------------------
    def write_rrd(self, path: Path) -> None:
        import rerun as rr

        from .rerun_sink import (
            APPLICATION_ID,
            FLUSH_TIMEOUT_S,
            LEG_COLORS,
            colour_legend,
            log_scene_static,
            log_urdf,
            pack_rgba,
            send_scene,
        )

        try:
            path.touch()
        except OSError as exc:
            raise OutputError(f"cannot create {path}: {exc.strerror or exc}") from None
        r = self.result
        rs = rr.RecordingStream(APPLICATION_ID, send_properties=False)
        rs.save(str(path), default_blueprint=system_blueprint(self.plot_ranges()))
        rs.send_recording_name(f"system run on {r.platform.name} ({r.engine})")
        rs.send_recording_start_time_nanos(self.start_ns)
        rs.send_property(system_property(), rr.AnyValues(**self.metadata()))
        rs.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rs.log("/legend", rr.TextDocument(colour_legend(self.force_scale) + "\n\nThe amber outline is the platform at "
                                          "the **commanded pose** (the reference), the solid one the plant's.",
                                          media_type="text/markdown"), static=True)
        log_scene_static(rs, self.drawing)
        d = self.drawing
        rs.log("/world/reference/plate", rr.Cylinders3D(lengths=[0.03], radii=[d.platform_radius], centers=[[0, 0, 0]],
                                                        colors=[GHOST_RGBA], fill_mode="majorwireframe",
                                                        line_radii=0.004), static=True)
        rs.log("/world/reference/joints", rr.Points3D(d.platform_joints, radii=0.02, colors=GHOST_RGBA,
                                                      labels=[f"p{i + 1} ref" for i in range(N_LEGS)],
                                                      show_labels=False), static=True)
        log_urdf(rs, self.urdf)
        for key, _, names in PLOTS + TAB_PLOTS:
            colors = (list(LEG_COLORS) * 2)[:len(names)] if names[0].startswith("leg") else [(200, 60, 60),
                                                                                                (60, 120, 220)]
            rs.log(f"/plots/{key}", rr.SeriesLines(names=list(names), colors=colors), static=True)
        rs.log("/plots/status", rr.SeriesLines(names=list(STATUS_SERIES), colors=[(200, 60, 60), (240, 170, 0)]),
               static=True)
        t = self.sim_ns.view("timedelta64[ns]")
        index = [rr.TimeColumn("sim_time", duration=t), rr.TimeColumn("step", sequence=self.step)]
        p = self.plant
        send_scene(rs, t, self.step, p.platform_translation.astype(np.float32),
                   p.platform_quaternion.astype(np.float32), p.leg_quaternion.astype(np.float32),
                   p.leg_length.astype(np.float32),
                   p.cylinder_length.astype(np.float32), p.rod_length.astype(np.float32), pack_rgba(self.colors),
                   d.base_joints.astype(np.float32), {})
        rs.send_columns("/world/reference", indexes=index, columns=rr.Transform3D.columns(
            translation=self.ref.platform_translation.astype(np.float32),
            quaternion=self.ref.platform_quaternion.astype(np.float32)))
        for key, values in self._plot_values().items():
            values = np.asarray(values, float).reshape(self.n, -1)
            rs.send_columns(f"/plots/{key}", indexes=index, columns=rr.Scalars.columns(
                scalars=values.reshape(-1)).partition(np.full(self.n, values.shape[1])))
        if self.events:
            steps = [e.step for e in self.events]
            ev = [rr.TimeColumn("sim_time", duration=self.sim_ns[steps].view("timedelta64[ns]")),
                  rr.TimeColumn("step", sequence=steps)]
            rs.send_columns("/events", indexes=ev, columns=rr.TextLog.columns(
                text=[e.text for e in self.events], level=[e.level for e in self.events]))
        try:
            rs.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:
            raise OutputError(f"writing {path} failed: rerun: {exc}") from None
        finally:
            rs.disconnect()

    def _plot_values(self) -> dict[str, np.ndarray]:
        r = self.result
        return {"force_feedforward": r.force_feedforward, "force_feedback": r.force_feedback,
                "force_total": r.force_total,
                "leg_length": np.concatenate([np.asarray(r.leg_length_ref, float),
                                              np.asarray(r.leg_length_plant, float)], axis=1),
                "tracking": np.stack([self.position_error_mm, self.angle_error_deg], axis=1),
                "status": np.stack([np.asarray(r.status_inverse, float), np.asarray(r.status_plant, float)], axis=1)}

    def plot_ranges(self) -> dict[str, tuple[float, float]]:
        """The y range of each plot from its data, the legend's corner left free (rerun_sink.plot_range)."""
        from .rerun_sink import plot_range

        out = {}
        for key, values in self._plot_values().items():
            finite = np.asarray(values, float)[np.isfinite(np.asarray(values, float))]
            if finite.size:
                out[key] = plot_range(float(finite.min()), float(finite.max()))
        return out


def system_blueprint(ranges: dict[str, tuple[float, float]] | None = None):
    """The system run's layout: the 3D view (plant solid, command as a ghost; the URDF hidden at
    first) with the status of both FMUs under it and tabs (events, colours, applied force, leg
    lengths); beside it the feedforward and feedback forces and the tracking errors."""
    import rerun.blueprint as rrb

    from .rerun_sink import URDF_ENTITY

    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop, visible=True)

    def plot(key: str, title: str) -> rrb.TimeSeriesView:
        axis = rrb.ScalarAxis(range=ranges[key], zoom_lock=False) if ranges and key in ranges else None
        return rrb.TimeSeriesView(name=title, origin=f"/plots/{key}", plot_legend=legend, axis_y=axis)

    status = rrb.TimeSeriesView(name="Status: inverse FMU, plant [-]", origin="/plots/status",
                                plot_legend=rrb.PlotLegend(corner=rrb.components.Corner2D.LeftTop, visible=True))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="Plant (solid) and command (ghost)", origin="/world",
                                  overrides={URDF_ENTITY: rrb.EntityBehavior(visible=False)}),
                rrb.Horizontal(status, rrb.Tabs(rrb.TextLogView(name="Events", origin="/events"),
                                                rrb.TextDocumentView(name="Colours", origin="/legend"),
                                                *(plot(key, title) for key, title, _ in TAB_PLOTS)),
                               column_shares=[1, 1]),
                row_shares=[3, 1]),
            rrb.Vertical(*(plot(key, title) for key, title, _ in PLOTS)),
            column_shares=[3, 2]),
        rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"))


def system_property() -> str:
    """Name of the rrd's recording property of a system run (its metadata)."""
    return METADATA.split(".")[1]


def is_system_rrd(path: Path) -> bool:
    """Whether the rrd at ``path`` is a system run's: by the summary.json beside it (its ``kind``)
    when there is one, else by the rrd's :func:`system_property` (a read of the whole file: the
    viewer's order of chunks puts the properties anywhere)."""
    summary = Path(path).with_name("summary.json")
    try:
        return json.loads(summary.read_text(encoding="utf-8")).get("kind") == KIND
    except (OSError, ValueError, AttributeError):
        pass
    from rerun.chunk import RrdReader

    return any(str(c.entity_path) == f"/__properties/{system_property()}"
               for c in RrdReader(path).stream() if c.is_static)


def read_system_summary(path: Path) -> dict:
    """Load and check a system run's summary.json; raises summary.SummaryError with a one-line
    reason (the keys `stewart check` compares: run.steps_done, run.steps_logged, status.steps)."""
    from .summary import SummaryError

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SummaryError(f"{path}: cannot read a JSON document ({exc})") from None
    for where, obj, keys in (("the document", doc, ("run", "tracking", "status", "legs")),):
        for key in keys:
            if not isinstance(obj.get(key) if isinstance(obj, dict) else None, dict | list):
                raise SummaryError(f"{path}: {where}.{key} is missing")
    run, status = doc["run"], doc["status"]
    for key in ("steps_done", "steps_planned"):
        if not isinstance(run.get(key), int) or isinstance(run.get(key), bool):
            raise SummaryError(f"{path}: run.{key} is missing or not an int")
    if not isinstance(status.get("steps"), int):
        raise SummaryError(f"{path}: status.steps is missing or not an int")
    if not isinstance(run.get("steps_logged", {}), dict):
        raise SummaryError(f"{path}: run.steps_logged is not an object of step counts")
    for key in ("max_position_error_mm", "max_angle_error_deg"):
        if not isinstance(doc["tracking"].get(key), int | float):
            raise SummaryError(f"{path}: tracking.{key} is missing or not a number")
    return doc


class _Event:
    """A status change of one FMU at point ``step`` (text, level as the run's events)."""

    def __init__(self, step: int, t_s: float, component: str, status: int, previous: int):
        from stewart_core.vocabulary import status_labels

        self.step, self.t_s, self.component, self.status, self.previous = step, t_s, component, status, previous
        self.level = "INFO" if status == 0 else "WARN"
        self.origin = f"stewart.{component}"
        self.text = (f"t = {t_s:.4f} s: {component} status {status} ({status_labels(status)}), "
                     f"was {previous} ({status_labels(previous)})")

    def as_dict(self) -> dict:
        return {"t_s": self.t_s, "step": self.step, "component": self.component, "status": self.status,
                "previous": self.previous, "text": self.text}


def _status_events(log: SystemLog) -> list[_Event]:
    """Every change of either FMU's status, in point order (the first point counts as a change
    from 0 if it is not 0)."""
    r = log.result
    out = []
    t = np.asarray(r.time_s, float)
    for component, status in (("inverse", r.status_inverse), ("plant", r.status_plant)):
        s = np.asarray(status, dtype=np.int64)
        prev = np.concatenate([[0], s[:-1]])
        for k in np.flatnonzero(s != prev).tolist():
            out.append(_Event(k, float(t[k]), component, int(s[k]), int(prev[k])))
    return sorted(out, key=lambda e: (e.step, e.component))
