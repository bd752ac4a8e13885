"""MCAP log of a run, for Foxglove: protobuf messages with Foxglove's well-known schemas.

Topics (log_time = publish_time = run start [Unix ns] + k h [integer ns] for step k; sequence = k):

=================  ==========================  ==================================================
topic              schema                      content
=================  ==========================  ==================================================
``/tf``            foxglove.FrameTransforms    at step 0 once: world->base (constant); every
                                               step: world->platform, base->leg<i>,
                                               leg<i>->leg<i>_rod (see scene.py)
``/scene``         foxglove.SceneUpdate        at 0 s, then every ``scene_period`` of sim time
                                               and at each step a leg's drawn parts change
                                               (outside the stroke): base and platform plates,
                                               joints, each leg's cylinder (coloured by force)
                                               and rod (telescoping, see scene.py)
``/legs``          stewart.LegStates           every step: actuator force, length, rate, accel,
                                               joint force and U-joint moment per leg
``/status``        stewart.PlatformStatus      every step: FMU status flags, Jacobian condition,
                                               fmi2DoStep status, discarded
``/inputs``        stewart.PlatformInputs      every step: pose, pose_dot, pose_ddot, f_ext, m_ext
``/events``        foxglove.Log                on every status change (Foxglove's Log panel)
=================  ==========================  ==================================================

Metadata records: ``stewart.run`` (record.run_metadata: FMU GUID and version, platform parameters,
trajectory, step size, package versions, the run's one start time, project revision and dirty flag,
``force_color_scale_N``: the force S at which the leg colours saturate, blue -S .. grey 0 .. red +S,
see scene.run_scales, and the SHA-256 of each attachment) at the start and ``stewart.result`` (steps done, discards,
interrupted or not, failure) at the end.  Attachments (at the start): the FMU that ran
(``StewartPlatform.fmu``), the platform file (``platform.toml``) and the trajectory source
(``trajectory.csv`` / ``trajectory.toml``) when it is a file -- what ``stewart replay`` needs.

Durability: chunks are zstd-compressed with message indexes; after every batch (at most one second
of sim time) the open chunk is closed and written and the file object flushed to the OS
(``Writer.flush``), so a killed process leaves every earlier chunk complete for a stream reader.
:meth:`McapSink.close` (called from the runner's ``finally``) writes the summary section.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from . import pbwire as pw
from . import record as rec
from . import schemas
from .errors import OutputError
from .record import RunInfo, StatusEvent, StepBatch, result_metadata, run_metadata
from .scene import N_LEGS, OUT_OF_STROKE_RGBA, ROD_RGBA, PlatformDrawing, RunScales, SceneBatch, force_colors

#: Larger than one batch's messages, so chunks end where the runner flushes (once per batch).
CHUNK_SIZE = 16 * 1024 * 1024


def _ts_rows(ts: np.ndarray) -> pw.Rows:
    return pw.Rows(ts.shape[0]).raw(ts)


def _vec(n: int, xyz: np.ndarray) -> pw.Rows:
    return pw.Rows(n).double(1, xyz[:, 0]).double(2, xyz[:, 1]).double(3, xyz[:, 2])


def _quat(n: int, q: np.ndarray) -> pw.Rows:
    return pw.Rows(n).double(1, q[:, 0]).double(2, q[:, 1]).double(3, q[:, 2]).double(4, q[:, 3])


class McapSink:
    """Writes one run to ``path``.  ``scene_period``: sim time between SceneUpdates [s]."""

    name = "mcap"

    def __init__(self, path: Path, drawing: PlatformDrawing, scales: RunScales, scene_period: float = 0.1):
        self.path = Path(path)
        self.drawing = drawing
        self.scales = scales
        self.force_scale = scales.force_N
        self.scene_period = scene_period
        self._fh = None
        self._writer: Writer | None = None
        self._next_scene_t = 0.0
        self._scene_shape: np.ndarray | None = None   # drawn part lengths and marks of the last /scene
        self.messages_written = 0
        #: steps whose messages are written and flushed to the OS
        self.steps_written = 0

    # ----------------------------------------------------------------------------------------

    def open(self, info: RunInfo) -> None:
        self.info = info
        try:
            self._fh = open(self.path, "wb")  # noqa: SIM115 -- closed in close(), which the runner always calls
        except OSError as exc:
            raise OutputError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        w = Writer(self._fh, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                   repeat_channels=True, repeat_schemas=True, use_chunking=True, use_statistics=True,
                   use_summary_offsets=True)
        self._writer = w
        w.start(profile="", library=f"stewart-fmu pipelines {info.versions.get('stewart-fmu', '?')}")

        def channel(topic: str, schema_name: str, data: bytes) -> int:
            sid = w.register_schema(name=schema_name, encoding="protobuf", data=data)
            return w.register_channel(topic=topic, message_encoding="protobuf", schema_id=sid)

        fox = {cls: build_file_descriptor_set(cls).SerializeToString()
               for cls in (FrameTransforms, SceneUpdate, Log)}
        own = schemas.file_descriptor_set()
        self._ch_tf = channel("/tf", "foxglove.FrameTransforms", fox[FrameTransforms])
        self._ch_scene = channel("/scene", "foxglove.SceneUpdate", fox[SceneUpdate])
        self._ch_legs = channel("/legs", "stewart.LegStates", own)
        self._ch_status = channel("/status", "stewart.PlatformStatus", own)
        self._ch_inputs = channel("/inputs", "stewart.PlatformInputs", own)
        self._ch_events = channel("/events", "foxglove.Log", fox[Log])
        for name, src in info.attachments.items():
            data = Path(src).read_bytes()
            if hashlib.sha256(data).hexdigest() != info.attachment_sha256.get(name):
                raise OutputError(f"{src} changed after the run started; cannot attach it as {name}")
            w.add_attachment(create_time=info.start_ns, log_time=info.start_ns, name=name,
                             media_type=_media_type(name), data=data)
        w.add_metadata("stewart.run", run_metadata(info))
        self._fh.flush()

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        """Append every step of ``batch``, then close the chunk and flush the file."""
        w = self._writer
        if w is None or batch.n == 0:
            return
        ns = self.info.time_ns(batch.step)
        tf = pw.encode_batch(ns, lambda idx, ts: self._frame_transforms(idx, ts, scene))
        legs = pw.encode_batch(ns, lambda idx, ts: self._leg_states(idx, ts, batch.outputs))
        status = pw.encode_batch(ns, lambda idx, ts: self._status(idx, ts, batch))
        inputs = pw.encode_batch(ns, lambda idx, ts: self._inputs(idx, ts, batch.inputs))
        scene_rows = self._scene_rows(batch, scene)
        event_at: dict[int, list[StatusEvent]] = {}
        for ev in events:
            event_at.setdefault(ev.step - int(batch.step[0]), []).append(ev)
        add = w.add_message
        ch_tf, ch_legs, ch_status, ch_inputs = self._ch_tf, self._ch_legs, self._ch_status, self._ch_inputs
        steps = batch.step.tolist()
        times = ns.tolist()
        if batch.n and int(batch.step[0]) == 0:
            add(ch_tf, times[0], _constant_transforms(times[0]), times[0], 0)
            self.messages_written += 1
        for k in range(batch.n):
            t, seq = times[k], steps[k]
            add(ch_tf, t, tf[k], t, seq)
            if k in scene_rows:
                add(self._ch_scene, t, self._scene_update(t, batch, scene, k), t, seq)
            add(ch_legs, t, legs[k], t, seq)
            add(ch_status, t, status[k], t, seq)
            add(ch_inputs, t, inputs[k], t, seq)
            for ev in event_at.get(k, ()):
                add(self._ch_events, t, _log_message(t, ev), t, seq)
        self.messages_written += 4 * batch.n + len(scene_rows) + len(events)
        _flush(w, self._fh)
        self.steps_written += batch.n

    def close(self, result: dict | None = None) -> None:
        """Finish the file (summary section, indexes) and close it.  Idempotent."""
        w, self._writer = self._writer, None
        try:
            if w is not None:
                if result is not None:
                    w.add_metadata("stewart.result", result_metadata(result))
                w.finish()
        finally:
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    # ----------------------------------------------------------------------------------------
    # per-step messages, vectorised (pbwire)

    def _frame_transforms(self, idx: np.ndarray, ts: np.ndarray, scene: SceneBatch) -> pw.Rows:
        g = idx.size
        ident = np.tile([0.0, 0.0, 0.0, 1.0], (g, 1))

        def transform(parent: str, child: str, trans: np.ndarray, quat: np.ndarray) -> pw.Rows:
            r = pw.Rows(g).sub(1, _ts_rows(ts)).const(pw.string_field(2, parent) + pw.string_field(3, child))
            return r.sub(4, _vec(g, trans)).sub(5, _quat(g, quat))

        top = pw.Rows(g)     # world -> base never changes: sent once, see _constant_transforms
        top.sub(1, transform("world", "platform", scene.platform_translation[idx], scene.platform_quaternion[idx]))
        for i in range(N_LEGS):
            b = np.broadcast_to(self.drawing.base_joints[i], (g, 3))
            top.sub(1, transform("base", f"leg{i + 1}", b, scene.leg_quaternion[idx, i]))
            rod = np.zeros((g, 3))
            rod[:, 2] = scene.leg_length[idx, i]
            top.sub(1, transform(f"leg{i + 1}", f"leg{i + 1}_rod", rod, ident))
        return top

    @staticmethod
    def _leg_states(idx: np.ndarray, ts: np.ndarray, outputs: np.ndarray) -> pw.Rows:
        out = outputs[idx]
        r = pw.Rows(idx.size).sub(1, _ts_rows(ts))
        for field, (_, cols) in enumerate(rec.LEG_COLUMNS, start=2):     # schemas.LEG_STATES_FIELDS
            r.packed_doubles(field, out[:, cols])
        return r

    @staticmethod
    def _status(idx: np.ndarray, ts: np.ndarray, batch: StepBatch) -> pw.Rows:
        return (pw.Rows(idx.size).sub(1, _ts_rows(ts)).small_uint(2, batch.status[idx])
                .double(3, batch.outputs[idx, rec.COND]).small_uint(4, batch.fmi_status[idx])
                .small_uint(5, (~batch.valid[idx]).astype(np.uint8)))

    @staticmethod
    def _inputs(idx: np.ndarray, ts: np.ndarray, inputs: np.ndarray) -> pw.Rows:
        x = inputs[idx]
        r = pw.Rows(idx.size).sub(1, _ts_rows(ts))
        for field, cols in enumerate(rec.INPUT_COLUMNS.values(), start=2):   # schemas.INPUT_FIELDS
            r.packed_doubles(field, x[:, cols])
        return r

    # ----------------------------------------------------------------------------------------
    # scene (protobuf runtime: a few messages per second of sim time)

    def _scene_rows(self, batch: StepBatch, scene: SceneBatch) -> set[int]:
        """Rows of the batch at which a SceneUpdate is due: every ``scene_period`` of sim time,
        and at every step whose drawn part lengths or out-of-stroke marks differ from the last
        SceneUpdate's (a leg beyond the stroke, and the step it comes back), so the telescoping
        parts overlap at every step (scene.py)."""
        shape = np.concatenate([scene.cylinder_length, scene.rod_length, scene.out_of_stroke.astype(float)], axis=1)
        prev = np.vstack([shape[:1] if self._scene_shape is None else self._scene_shape[None], shape[:-1]])
        changed = np.any(shape != prev, axis=1)
        rows = set()
        for k, t in enumerate(batch.t.tolist()):
            if t >= self._next_scene_t - 1e-12 or changed[k]:
                rows.add(k)
                if t >= self._next_scene_t - 1e-12:
                    self._next_scene_t = t + self.scene_period
        if batch.n:
            self._scene_shape = shape[-1].copy()
        return rows

    def _scene_update(self, t_ns: int, batch: StepBatch, scene: SceneBatch, k: int) -> bytes:
        d = self.drawing
        upd = SceneUpdate()
        grey, dark = (0.55, 0.57, 0.6, 1.0), (0.25, 0.27, 0.3, 1.0)

        def entity(eid: str, frame: str) -> SceneEntity:
            e = upd.entities.add(id=eid, frame_id=frame, frame_locked=True)
            e.timestamp.FromNanoseconds(t_ns)
            return e

        def cylinder(e: SceneEntity, z: float, diameter: float, height: float, rgba) -> CylinderPrimitive:
            c = e.cylinders.add(bottom_scale=1.0, top_scale=1.0)
            c.pose.position.z = z
            c.pose.orientation.w = 1.0
            c.size.x = c.size.y = diameter
            c.size.z = height
            c.color.CopyFrom(Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))
            return c

        def spheres(e: SceneEntity, points: np.ndarray, rgba) -> None:
            for p in points:
                s: SpherePrimitive = e.spheres.add()
                s.pose.position.x, s.pose.position.y, s.pose.position.z = (float(v) for v in p)
                s.pose.orientation.w = 1.0
                s.size.x = s.size.y = s.size.z = 0.05
                s.color.CopyFrom(Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))

        base = entity("base", "base")
        cylinder(base, -0.015, 2 * d.base_radius, 0.03, grey)
        spheres(base, d.base_joints, dark)
        plat = entity("platform", "platform")
        cylinder(plat, 0.0, 2 * d.platform_radius, 0.03, (0.35, 0.55, 0.8, 0.9))
        spheres(plat, d.platform_joints, dark)
        colors = force_colors(batch.outputs[k, rec.FORCE], self.force_scale) / 255.0
        for i in range(N_LEGS):
            cyl_len, rod_len = float(scene.cylinder_length[k, i]), float(scene.rod_length[k, i])
            e = entity(f"leg{i + 1}", f"leg{i + 1}")
            cylinder(e, cyl_len / 2, 2 * d.cylinders[i].radius, cyl_len, tuple(colors[i]))
            label: TextPrimitive = e.texts.add(text=f"leg {i + 1}", billboard=True, font_size=14.0,
                                               scale_invariant=True)
            label.pose.position.z = cyl_len
            label.pose.orientation.w = 1.0
            label.color.CopyFrom(Color(r=1.0, g=1.0, b=1.0, a=1.0))
            r = entity(f"leg{i + 1}_rod", f"leg{i + 1}_rod")
            rgba = OUT_OF_STROKE_RGBA if scene.out_of_stroke[k, i] else ROD_RGBA
            cylinder(r, -rod_len / 2, 2 * d.rods[i].radius, rod_len, tuple(c / 255.0 for c in rgba))
        return upd.SerializeToString()


def _flush(w: Writer, fh) -> None:
    """Close the open chunk, write it and its message indexes, and flush the file to the OS."""
    if hasattr(w, "flush"):          # mcap >= 1.3
        w.flush()
    else:                            # older mcap: the same steps through the writer's private API
        w._Writer__finalize_chunk()  # noqa: SLF001
        w._Writer__flush()           # noqa: SLF001
        fh.flush()


def _constant_transforms(t_ns: int) -> bytes:
    """The transforms that never change (world -> base, the identity), once at the first step:
    Foxglove keeps a frame's latest transform, so they hold for the whole run."""
    msg = FrameTransforms()
    tf = msg.transforms.add(parent_frame_id="world", child_frame_id="base")
    tf.timestamp.FromNanoseconds(t_ns)
    tf.rotation.w = 1.0
    tf.translation.x = tf.translation.y = tf.translation.z = 0.0
    return msg.SerializeToString()


def _log_message(t_ns: int, ev: StatusEvent) -> bytes:
    msg = Log(level=Log.INFO if ev.status == 0 and not ev.discarded else Log.WARNING, message=ev.text,
              name="stewart.fmu", file="", line=0)
    msg.timestamp.FromNanoseconds(t_ns)
    return msg.SerializeToString()


def _media_type(name: str) -> str:
    return {".fmu": "application/zip", ".toml": "application/toml", ".csv": "text/csv"}.get(
        Path(name).suffix.lower(), "application/octet-stream")
