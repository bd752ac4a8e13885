"""MCAP log of a run, for Foxglove: protobuf messages with Foxglove's well-known schemas.

Topics (log_time = publish_time = run start [Unix ns] + k h [integer ns] for step k, so the step
index of a message is (log_time - start_time_ns) / h; sequence: the channel's message count, 1, 2, ...):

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
``/events``        foxglove.Log                on every status change (name ``stewart.fmu``) and
                                               parameter change (``stewart.parameters``), for
                                               Foxglove's Log panel; no channel in a run with
                                               neither
=================  ==========================  ==================================================

Metadata records: ``stewart.run`` (record.run_metadata: FMU GUID and version, platform parameters,
trajectory, step size, infeasible-pose policy, planned parameter changes, package versions, the
run's one start time, project revision and dirty flag,
``force_color_scale_N``: the force S at which the leg colours saturate, blue -S .. grey 0 .. red +S,
see scene.run_scales, and the SHA-256 of each attachment) at the start and ``stewart.result`` (steps done, discards,
interrupted or not, failure) at the end.  Attachments (at the start): the FMU that ran
(``StewartPlatform.fmu``), the platform file (``platform.toml``) and the trajectory source
(``trajectory.csv`` / ``trajectory.toml``) when it is a file -- what ``stewart replay`` needs.

Writer: foxglove-sdk's MCAP writer (Rust, the ``mcap`` crate): one call per message instead of
the pure-Python ``mcap`` writer's ~15 us of record building per message, which made the MCAP the
slowest part of a run (benchmarks/bench_runner.py; docs/performance.md).  The messages themselves
are encoded here (pbwire: a batch at a time with numpy; the protobuf runtime only for the few
SceneUpdates), and the schemas are the official descriptors, so what the file holds does not
depend on the writer.

Durability: chunks are compressed (lz4 by default, zstd with ``--mcap-compression zstd``) with
message indexes; after every batch (at most one second
of sim time) the open chunk is closed and written and the file flushed to the OS
(``MCAPWriter.flush``), so a killed process leaves every earlier chunk complete for a stream
reader.  :meth:`McapSink.close` (called from the runner's ``finally``) writes the summary section.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import foxglove
import numpy as np
from foxglove import Context, Schema
from foxglove import open_mcap as _open_mcap
from foxglove._foxglove_py import BaseChannel
from foxglove.channel import Channel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.schema import build_file_descriptor_set

from . import pbwire as pw
from . import record as rec
from . import schemas
from .errors import OutputError
from .record import RunInfo, StatusEvent, StepBatch, result_metadata, run_metadata
from .scene import N_LEGS, PlatformDrawing, RunScales, SceneBatch, part_colors
from .tuning import ParamChange
from .urdf import ROBOT_DESCRIPTION_ATTACHMENT

#: Largest chunk of run.mcap [bytes, uncompressed], at any step rate: a reader decompresses a whole
#: chunk to read one of its messages (Foxglove's web app holds several), and one batch (1 s of sim
#: time, where the runner flushes) is ~2.5 MB at 1 kHz but ~25 MB at 10 kHz.
MAX_CHUNK_BYTES = 4 * 1024 * 1024
#: The writer's chunk_size: it closes a chunk after the message that takes it past this size, so
#: this stays the largest message (a whole SceneUpdate, ~5 KB) and then some below MAX_CHUNK_BYTES.
#: At 1 kHz chunks mostly still end where the runner flushes.
CHUNK_SIZE = MAX_CHUNK_BYTES - 64 * 1024
#: zstd level of the chunks, with ``compression="zstd"``: level 1 makes these chunks 4% larger than
#: the usual level 3 (948 instead of 914 bytes per step) at half the CPU (3.7 instead of 7.2 us per
#: step), measured by recompressing the chunks of a 10,000-step sine run with zstandard.
ZSTD_LEVEL = 1
#: The chunk compressions, by the names of record.MCAP_COMPRESSIONS.
_COMPRESSION = {"lz4": MCAPCompression.Lz4, "zstd": MCAPCompression.Zstd}


def _ts_rows(ts: np.ndarray) -> pw.Rows:
    return pw.Rows(ts.shape[0]).raw(ts)


def _vec(n: int, xyz: np.ndarray) -> pw.Rows:
    return pw.Rows(n).doubles(1, xyz)          # foxglove.Vector3: x 1, y 2, z 3


def _quat(n: int, q: np.ndarray) -> pw.Rows:
    return pw.Rows(n).doubles(1, q)            # foxglove.Quaternion: x 1, y 2, z 3, w 4


def _const_rows(n: int, data: bytes) -> pw.Rows:
    """``n`` rows that all hold ``data`` (a field whose value never changes)."""
    return pw.Rows(n).const(data)


def _transform(ts: pw.Rows, frames: pw.Rows, translation: pw.Rows, rotation: pw.Rows) -> pw.Rows:
    """foxglove.FrameTransform rows: timestamp 1, parent/child frame ids 2 and 3 (``frames``, both
    fields), translation 4, rotation 5."""
    return pw.Rows(ts.n).sub(1, ts).sub_parts(frames).sub(4, translation).sub(5, rotation)


def _leg_layout() -> tuple[np.ndarray, int, np.ndarray]:
    """(the bytes of a step's six LegStates fields with every value zero, the width of a field's
    key + length, (6, fields) the output columns of each leg's values in LegState's field order)."""
    k = len(rec.LEG_COLUMNS)
    body = pw.Rows(1).doubles(1, np.zeros((1, k))).messages()[0]          # a LegState: tag + 8 bytes each
    keys = [pw.tag(2 + i, pw.WIRE_LEN) + pw.varint(len(body)) for i in range(N_LEGS)]
    if len({len(key) for key in keys}) != 1:
        raise AssertionError("LegStates' leg keys differ in width")
    template = np.frombuffer(b"".join(key + body for key in keys), dtype=np.uint8)
    columns = np.array([[np.arange(len(rec.OUTPUT_NAMES))[cols][i] for _, cols in rec.LEG_COLUMNS]
                        for i in range(N_LEGS)])
    return template, len(keys[0]), columns


#: See _leg_layout: LegStates' six leg fields, as one block per step.
_LEG_TEMPLATE, _LEG_KEY_WIDTH, _LEG_COLUMNS = _leg_layout()
#: The identity rotation as proto3 writes it: only w = 1 (fields 1-3, x y z = 0, left out, as
#: the official serialiser leaves out every zero scalar; a reader takes a missing double as 0).
_IDENTITY_QUATERNION = pw.Rows(1).double(4, np.ones(1)).messages()[0]


class McapSink:
    """Writes one run to ``path``.  ``scene_period``: sim time between SceneUpdates [s];
    ``compression``: of the chunks, "lz4" or "zstd" (level :data:`ZSTD_LEVEL`)."""

    name = "mcap"

    def __init__(self, path: Path, drawing: PlatformDrawing, scales: RunScales, scene_period: float = 0.1,
                 compression: str = rec.MCAP_COMPRESSIONS[0]):
        if compression not in _COMPRESSION:
            raise ValueError(f"unknown MCAP compression {compression!r}")
        self.path = Path(path)
        self.compression = compression
        self.drawing = drawing
        self.scales = scales
        self.force_scale = scales.force_N
        self.scene_period = scene_period
        self._context: Context | None = None
        self._plates: tuple[bytes, bytes] | None = None
        self._legs_update: tuple[SceneUpdate, list[tuple]] | None = None
        self._leg_field_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._writer = None
        self._next_scene_t = 0.0
        self._scene_valid: int | None = None          # whether the last step written had valid outputs
        self._scene_shape: np.ndarray | None = None   # drawn part lengths and marks of the last step written
        #: steps whose messages are written and flushed to the OS
        self.steps_written = 0

    # ----------------------------------------------------------------------------------------

    def prepare(self) -> None:
        """Create the file and its channels (what needs no run info)."""
        self._context, self._writer = open_writer(self.path, self.compression)

        def channel(topic: str, schema_name: str, data: bytes) -> BaseChannel:
            return make_channel(self._context, topic, schema_name, data)

        fox = {cls: foxglove_schema(cls) for cls in (FrameTransforms, SceneUpdate, Log)}
        own = schemas.file_descriptor_set()
        self._ch_tf = channel("/tf", "foxglove.FrameTransforms", fox[FrameTransforms])
        self._ch_scene = channel("/scene", "foxglove.SceneUpdate", fox[SceneUpdate])
        self._ch_legs = channel("/legs", "stewart.LegStates", own)
        self._ch_status = channel("/status", "stewart.PlatformStatus", own)
        self._ch_inputs = channel("/inputs", "stewart.PlatformInputs", own)
        self._ch_events = channel("/events", "foxglove.Log", fox[Log])
        self._ch_robot = channel("/robot_description", "stewart.RobotDescription", own)

    def open(self, info: RunInfo) -> None:
        """The run's attachments and metadata (after :meth:`prepare`)."""
        self.info = info
        w = self._writer
        if w is None:
            raise OutputError(f"{self.path}: not prepared")
        try:
            for name, src in info.attachments.items():
                data = Path(src).read_bytes()
                if hashlib.sha256(data).hexdigest() != info.attachment_sha256.get(name):
                    raise OutputError(f"{src} changed after the run started; cannot attach it as {name}")
                w.attach(create_time=info.start_ns, log_time=info.start_ns, name=name,
                         media_type=_media_type(name), data=data)
            if info.robot_description:      # the URDF: attached, and on /robot_description for Foxglove
                robot = info.robot_description.encode()
                w.attach(create_time=info.start_ns, log_time=info.start_ns, name=ROBOT_DESCRIPTION_ATTACHMENT,
                         media_type="application/xml", data=robot)
                self._ch_robot.log(pw.string_field(1, info.robot_description), info.start_ns)
            w.write_metadata("stewart.run", run_metadata(info))
        except RuntimeError as exc:   # a write failed (the attachments are ~1 MB: a nearly full disk)
            raise self._write_error(exc) from None
        self._flush()

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        """Append every step of ``batch``, then close the chunk and flush the file."""
        w = self._writer
        if w is None or batch.n == 0:
            return
        ns = self.info.time_ns(batch.step)
        groups = pw.timestamp_groups(ns)
        tf = pw.encode_batch(groups, lambda idx, ts: self._frame_transforms(idx, ts, scene))
        legs = pw.encode_batch(groups, lambda idx, ts: self._leg_states(idx, ts, batch.outputs, ~batch.valid))
        status = pw.encode_batch(groups, lambda idx, ts: self._status(idx, ts, batch))
        inputs = pw.encode_batch(groups, lambda idx, ts: self._inputs(idx, ts, batch.inputs))
        scene_rows = self._scene_rows(batch, scene)
        event_at: dict[int, list[StatusEvent]] = {}
        for ev in events:
            event_at.setdefault(ev.step - int(batch.step[0]), []).append(ev)
        tf_log, legs_log = self._ch_tf.log, self._ch_legs.log
        status_log, inputs_log = self._ch_status.log, self._ch_inputs.log
        times = ns.tolist()
        if int(batch.step[0]) == 0:
            tf_log(_constant_transforms(times[0]), times[0])
        for k in range(batch.n):
            t = times[k]
            tf_log(tf[k], t)
            if k in scene_rows:
                self._ch_scene.log(self._scene_update(t, batch, scene, k, scene_rows[k]), t)
            legs_log(legs[k], t)
            status_log(status[k], t)
            inputs_log(inputs[k], t)
            for ev in event_at.get(k, ()):
                self._ch_events.log(_log_message(t, ev), t)
        self._flush()
        self.steps_written += batch.n

    def _flush(self) -> None:
        """Close the open chunk, write it and its message indexes, and flush the file to the OS."""
        try:
            self._writer.flush()
        except RuntimeError as exc:   # what foxglove-sdk raises when a write failed
            raise self._write_error(exc) from None

    def _write_error(self, exc: Exception) -> OutputError:
        why = "is the disk full or the directory gone?" if self.path.parent.exists() else "the directory is gone"
        return OutputError(f"writing {self.path} failed: {exc} ({why})")

    def close(self, result: dict | None = None) -> None:
        """Finish the file (summary section, indexes) and close it.  Idempotent."""
        w, self._writer = self._writer, None
        if w is None:
            return
        try:
            try:
                if result is not None:
                    w.write_metadata("stewart.result", result_metadata(result))
            finally:
                w.close()
        except RuntimeError as exc:
            raise self._write_error(exc) from None

    # ----------------------------------------------------------------------------------------
    # per-step messages, vectorised (pbwire)

    def _frame_transforms(self, idx: np.ndarray, ts: np.ndarray, scene: SceneBatch) -> pw.Rows:
        """FrameTransforms of the steps ``idx``: world -> platform, then per leg i base -> leg<i>
        and leg<i> -> leg<i>_rod.  The twelve leg transforms of a step are built as six rows of
        one (base -> leg, leg -> rod) pair -- the same layout for every leg, as the frame names
        have the same length -- so a batch costs a few numpy operations, not one set per leg."""
        g = idx.size
        top = pw.Rows(g)     # world -> base never changes: sent once, see _constant_transforms
        world_platform = _const_rows(g, pw.string_field(2, "world") + pw.string_field(3, "platform"))
        top.sub(1, _transform(_ts_rows(ts), world_platform, _vec(g, scene.platform_translation[idx]),
                              _quat(g, scene.platform_quaternion[idx])))
        m = g * N_LEGS       # rows (step, leg), step-major: reshaped to one row per step below
        ts_legs = _ts_rows(np.repeat(ts, N_LEGS, axis=0))
        base_leg, leg_rod, base_joint = self._leg_fields()
        pair = pw.Rows(m)
        pair.sub(1, _transform(ts_legs, pw.Rows(m).raw(np.tile(base_leg, (g, 1))),
                               pw.Rows(m).raw(np.tile(base_joint, (g, 1))),
                               _quat(m, scene.leg_quaternion[idx].reshape(m, 4))))
        # the rod frame sits at the S joint, the leg's length up the leg's z axis (x = y = 0 left
        # out, as proto3 does: 270 bytes a step less to encode and compress)
        rod = pw.Rows(m).double(3, scene.leg_length[idx].reshape(m))
        pair.sub(1, _transform(ts_legs, pw.Rows(m).raw(np.tile(leg_rod, (g, 1))), rod,
                               _const_rows(m, _IDENTITY_QUATERNION)))
        return top.raw(pair.matrix().reshape(g, -1))

    def _leg_fields(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(6, w) uint8, a row per leg: the parent/child frame fields of base -> leg<i>, those of
        leg<i> -> leg<i>_rod, and the Vector3 of the U joint b_i (the base -> leg<i> translation)."""
        if self._leg_field_rows is None:
            def rows(parts: list[bytes]) -> np.ndarray:
                return np.stack([np.frombuffer(p, dtype=np.uint8) for p in parts])

            names = [f"leg{i + 1}" for i in range(N_LEGS)]
            self._leg_field_rows = (
                rows([pw.string_field(2, "base") + pw.string_field(3, n) for n in names]),
                rows([pw.string_field(2, n) + pw.string_field(3, f"{n}_rod") for n in names]),
                rows([_vec(1, b[None]).messages()[0] for b in self.drawing.base_joints]))
        return self._leg_field_rows

    @staticmethod
    def _leg_states(idx: np.ndarray, ts: np.ndarray, outputs: np.ndarray, held: np.ndarray) -> pw.Rows:
        """LegStates of the steps ``idx``: a LegState per leg (fields leg1..leg6, the outputs in
        LegState's field order, fixed 64-bit doubles), then ``held``.  The six LegStates of a
        step have one layout, so a step's are one block: the keys in place (:data:`_LEG_TEMPLATE`)
        and the values copied in as 8-byte items, gathered by one index (:data:`_LEG_COLUMNS`)."""
        g = idx.size
        values = np.ascontiguousarray(outputs[idx][:, _LEG_COLUMNS], dtype="<f8")     # (g, 6, fields)
        block = np.empty((g, _LEG_TEMPLATE.size), dtype=np.uint8)
        block[...] = _LEG_TEMPLATE
        if g:
            k = _LEG_COLUMNS.shape[1]
            dst = np.ndarray((g, N_LEGS, k), dtype="V8", buffer=block, offset=_LEG_KEY_WIDTH + 1,
                             strides=(_LEG_TEMPLATE.size, _LEG_TEMPLATE.size // N_LEGS, 9))
            dst[...] = values.view("V8")
        r = pw.Rows(g).sub(1, _ts_rows(ts)).raw(block)
        # then ``held`` (at every step, also false: one row layout for the vectorised encoder)
        return r.small_uint(len(schemas.LEG_FIELDS) + 2, held[idx].astype(np.uint8))

    @staticmethod
    def _status(idx: np.ndarray, ts: np.ndarray, batch: StepBatch) -> pw.Rows:
        field = {name: number for number, name in enumerate(schemas.STATUS_FIELDS, start=2)}
        r = pw.Rows(idx.size).sub(1, _ts_rows(ts)).small_uint(field["status"], batch.status[idx])
        for name, col in rec.SCALAR_COLUMNS:
            r.double(field[name], batch.outputs[idx, col])
        return (r.small_uint(field["fmi_status"], batch.fmi_status[idx])
                .small_uint(field["discarded"], (~batch.valid[idx]).astype(np.uint8)))

    @staticmethod
    def _inputs(idx: np.ndarray, ts: np.ndarray, inputs: np.ndarray) -> pw.Rows:
        x = inputs[idx]
        r = pw.Rows(idx.size).sub(1, _ts_rows(ts))
        for field, cols in enumerate(rec.INPUT_COLUMNS.values(), start=2):   # schemas.INPUT_FIELDS
            r.packed_doubles(field, x[:, cols])
        return r

    # ----------------------------------------------------------------------------------------
    # scene (protobuf runtime: a few messages per second of sim time)

    def _scene_rows(self, batch: StepBatch, scene: SceneBatch) -> dict[int, np.ndarray | None]:
        """Rows of the batch at which a SceneUpdate is due, each with what it holds: every
        ``scene_period`` of sim time the whole scene (None), and at every other step whose drawn
        part lengths or out-of-stroke marks differ from the step before (a leg beyond the stroke,
        and the step it comes back) only the leg parts that changed (a (6, 2) bool mask, cylinder and
        rod of each leg; Foxglove keeps the other entities), so the telescoping parts overlap at
        every step (scene.py) and such a step costs a few parts, not the whole scene."""
        shape = np.stack([scene.cylinder_length, scene.rod_length, scene.out_of_stroke.astype(float)], axis=2)
        prev = np.concatenate([shape[:1] if self._scene_shape is None else self._scene_shape[None], shape[:-1]])
        differs = shape != prev
        # (n, 6, 2): leg i's cylinder (its length) or rod (its length or mark) changed at row k
        changed = np.stack([differs[..., 0], differs[..., 1] | differs[..., 2]], axis=2)
        rows: dict[int, np.ndarray | None] = {int(k): changed[k] for k in np.flatnonzero(changed.any(axis=(1, 2)))}
        # where the outputs become held or valid again, the whole scene: every cylinder turns
        # faint (held forces) or back
        valid = batch.valid.astype(np.int8)
        prev_valid = np.concatenate([[valid[0] if self._scene_valid is None else self._scene_valid], valid[:-1]])
        for k in np.flatnonzero(valid != prev_valid):
            rows[int(k)] = None
        # the periodic ones: the first step at or after each due time (a search per update, not
        # a test per step)
        t = batch.t
        k = int(np.searchsorted(t, self._next_scene_t - 1e-12, side="left"))
        while k < t.size:
            rows[k] = None
            self._next_scene_t = float(t[k]) + self.scene_period
            k = int(np.searchsorted(t, self._next_scene_t - 1e-12, side="left"))
        if batch.n:
            self._scene_shape = shape[-1].copy()
            self._scene_valid = int(valid[-1])
        return rows

    def _scene_update(self, t_ns: int, batch: StepBatch, scene: SceneBatch, k: int,
                      only_legs: np.ndarray | None = None) -> bytes:
        """The SceneUpdate at row ``k``: the plates and joints (the same in every update, so
        serialised once, see :meth:`_plate_entities`) and each leg's cylinder and rod; with
        ``only_legs`` (a (6, 2) bool mask: each leg's cylinder, rod) just those entities."""
        sec, nanos = divmod(t_ns, 1_000_000_000)
        # SceneUpdate.entities is field 2; SceneEntity.timestamp is field 1, so the timestamp put
        # before the rest of an entity is that entity serialised in field order
        stamp_field = _len_field(1, pw.timestamp_body(t_ns))
        plates = b"" if only_legs is not None else \
            b"".join(_len_field(2, stamp_field + rest) for rest in self._plate_entities())
        upd, legs = self._leg_entities()
        colors = part_colors(batch.outputs[k:k + 1, rec.FORCE], self.force_scale, batch.valid[k:k + 1],
                             scene.out_of_stroke[k:k + 1])[0] / 255.0
        for i, (entities, cyl, label_position, rod, rod_color) in enumerate(legs):
            for e in entities:
                e.timestamp.seconds, e.timestamp.nanos = sec, nanos
            cyl_len, rod_len = float(scene.cylinder_length[k, i]), float(scene.rod_length[k, i])
            cyl.pose.position.z, cyl.size.z = cyl_len / 2, cyl_len
            cyl.color.r, cyl.color.g, cyl.color.b, cyl.color.a = (float(c) for c in colors[i])   # faint: held
            label_position.z = cyl_len
            rod.pose.position.z, rod.size.z = -rod_len / 2, rod_len
            rod_color.r, rod_color.g, rod_color.b, rod_color.a = (float(c) for c in colors[N_LEGS + i])
        if only_legs is None:
            return plates + upd.SerializeToString()
        # repeated field 2 of the chosen entities: the SceneUpdate that holds just them
        return b"".join(_len_field(2, legs[i][0][part].SerializeToString()) for i, part in np.argwhere(only_legs))

    def _leg_entities(self) -> tuple[SceneUpdate, list[tuple]]:
        """The SceneUpdate of the legs, built once and then only updated in place (building it
        anew, 12 entities, cost ~150 us an update): per leg (its two entities, the cylinder,
        the label's position, the rod cylinder, the rod's colour)."""
        if self._legs_update is None:
            upd, legs, d = SceneUpdate(), [], self.drawing
            for i in range(N_LEGS):
                e = _entity(upd, f"leg{i + 1}", f"leg{i + 1}", Timestamp())
                cyl = _cylinder(e, 0.0, 2 * d.cylinders[i].radius, 0.0, (0.5, 0.5, 0.5, 1.0))
                label: TextPrimitive = e.texts.add(text=f"leg {i + 1}", billboard=True, font_size=14.0,
                                                   scale_invariant=True)
                label.pose.orientation.w = 1.0
                label.color.CopyFrom(Color(r=1.0, g=1.0, b=1.0, a=1.0))
                r = _entity(upd, f"leg{i + 1}_rod", f"leg{i + 1}_rod", Timestamp())
                rod = _cylinder(r, 0.0, 2 * d.rods[i].radius, 0.0, (0.5, 0.5, 0.5, 1.0))
                legs.append(((e, r), cyl, label.pose.position, rod, rod.color))
            self._legs_update = (upd, legs)
        return self._legs_update

    def _plate_entities(self) -> tuple[bytes, bytes]:
        """The base and platform entities (plate and joints) serialised without their timestamp."""
        if self._plates is None:
            d = self.drawing
            upd = SceneUpdate()
            grey, dark = (0.55, 0.57, 0.6, 1.0), (0.25, 0.27, 0.3, 1.0)
            base = _entity(upd, "base", "base", None)
            _cylinder(base, -0.015, 2 * d.base_radius, 0.03, grey)
            _spheres(base, d.base_joints, dark)
            plat = _entity(upd, "platform", "platform", None)
            _cylinder(plat, 0.0, 2 * d.platform_radius, 0.03, (0.35, 0.55, 0.8, 0.9))
            _spheres(plat, d.platform_joints, dark)
            self._plates = (base.SerializeToString(), plat.SerializeToString())
        return self._plates


def open_writer(path: Path, compression: str) -> tuple[Context, object]:
    """(a Context of the file's own, foxglove-sdk's MCAP writer of ``path``) with this module's
    chunking (:data:`CHUNK_SIZE`), ``compression`` ("lz4" or "zstd") and full indexes."""
    level = {"compression_level": ZSTD_LEVEL} if compression == "zstd" else {}
    opts = MCAPWriteOptions(compression=_COMPRESSION[compression], **level,
                            # compression in the writer thread: a worker thread gave no gain on 2 cores
                            compression_threads=0,
                            chunk_size=CHUNK_SIZE, profile="",
                            # each chunk built in memory and written whole at a flush: a killed
                            # writer leaves whole chunks, never one with a placeholder length
                            disable_seeking=True)
    # The writer reports a failed write (full disk, vanished directory) by raising from
    # flush/close, and also by a log line per message after it: keep those out of the
    # runner's one-line error (FOXGLOVE_LOG_LEVEL=warn brings them back).
    foxglove.set_log_level("CRITICAL")
    context = Context()      # this file's own channels: never shared with another file
    try:
        return context, _open_mcap(path, allow_overwrite=True, context=context, writer_options=opts)
    except OSError as exc:
        raise OutputError(f"cannot create {path}: {exc.strerror or exc}") from None


def make_channel(context: Context, topic: str, schema_name: str, data: bytes) -> BaseChannel:
    """A protobuf channel of ``context``: its compiled core, whose log(bytes, log_time) skips the
    Python wrapper's type dispatch (~0.7 us per message, 4 messages per step)."""
    return Channel(topic, message_encoding="protobuf", context=context,
                   schema=Schema(name=schema_name, encoding="protobuf", data=data)).base


def foxglove_schema(cls: type) -> bytes:
    """The FileDescriptorSet of one of Foxglove's well-known message classes."""
    return build_file_descriptor_set(cls).SerializeToString()


def _len_field(field: int, data: bytes) -> bytes:
    return pw.tag(field, pw.WIRE_LEN) + pw.varint(len(data)) + data


def _entity(upd: SceneUpdate, eid: str, frame: str, stamp: Timestamp | None) -> SceneEntity:
    e = upd.entities.add(id=eid, frame_id=frame, frame_locked=True)
    if stamp is not None:
        e.timestamp.CopyFrom(stamp)
    return e


def _cylinder(e: SceneEntity, z: float, diameter: float, height: float, rgba) -> CylinderPrimitive:
    c = e.cylinders.add(bottom_scale=1.0, top_scale=1.0)
    c.pose.position.z = z
    c.pose.orientation.w = 1.0
    c.size.x = c.size.y = diameter
    c.size.z = height
    c.color.CopyFrom(Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))
    return c


def _spheres(e: SceneEntity, points: np.ndarray, rgba) -> None:
    for p in points:
        s: SpherePrimitive = e.spheres.add()
        s.pose.position.x, s.pose.position.y, s.pose.position.z = (float(v) for v in p)
        s.pose.orientation.w = 1.0
        s.size.x = s.size.y = s.size.z = 0.05
        s.color.CopyFrom(Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))


def _constant_transforms(t_ns: int) -> bytes:
    """The transforms that never change (world -> base, the identity), once at the first step:
    Foxglove keeps a frame's latest transform, so they hold for the whole run."""
    msg = FrameTransforms()
    tf = msg.transforms.add(parent_frame_id="world", child_frame_id="base")
    tf.timestamp.FromNanoseconds(t_ns)
    tf.rotation.w = 1.0
    tf.translation.x = tf.translation.y = tf.translation.z = 0.0
    return msg.SerializeToString()


def _log_message(t_ns: int, ev: StatusEvent | ParamChange) -> bytes:
    msg = Log(level=Log.INFO if ev.level == "INFO" else Log.WARNING, message=ev.text, name=ev.origin, file="",
              line=0)
    msg.timestamp.FromNanoseconds(t_ns)
    return msg.SerializeToString()


def _media_type(name: str) -> str:
    return {".fmu": "application/zip", ".toml": "application/toml", ".csv": "text/csv"}.get(
        Path(name).suffix.lower(), "application/octet-stream")
