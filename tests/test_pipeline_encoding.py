"""The vectorised protobuf rows decode with the official classes to exactly what went in."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

import stewart_core as sc
from pipelines import pbwire as pw
from pipelines import record as rec
from pipelines import schemas
from pipelines.mcap_sink import McapSink
from pipelines.record import StepBatch
from pipelines.scene import PlatformDrawing, RunScales, quaternions, rotation_matrices, scene_batch


def _batch(n: int, rng) -> StepBatch:
    params = sc.builtin_params("reference")
    pose = params.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.05, 0.05, 0.1], size=(n, 6))
    inputs = np.hstack([pose, rng.normal(size=(n, 18))])
    outputs = rng.normal(size=(n, len(rec.OUTPUT_NAMES))) * 100
    return StepBatch(np.arange(n, dtype=np.int64), np.arange(n) * 0.37, inputs, outputs,
                     rng.integers(0, 16, n).astype(np.int32), rng.integers(0, 3, n).astype(np.int8), [])


def test_timestamps_of_every_width_roundtrip():
    ns = np.array([0, 1, 127, 128, 999_999_999, 1_000_000_000, 1_765_000_000_123_456_789, 2**40 + 5])
    for idx, body in pw.timestamp_groups(ns):
        from google.protobuf.timestamp_pb2 import Timestamp

        for i, row in zip(idx, body, strict=True):
            ts = Timestamp.FromString(row.tobytes())
            assert ts.seconds * 1_000_000_000 + ts.nanos == ns[i]


def test_frame_transforms_and_leg_states_decode_exactly():
    rng = np.random.default_rng(1)
    params = sc.builtin_params("reference")
    drawing = PlatformDrawing.of(params)
    batch = _batch(50, rng)
    scene = scene_batch(drawing, batch.inputs[:, rec.POSE])
    sink = McapSink(Path("unused.mcap"), drawing, RunScales(500.0, {}))   # only the encoders are used
    ns = 1_765_000_000_000_000_000 + np.round(batch.t * 1e9).astype(np.int64)
    tf = pw.encode_batch(ns, lambda idx, ts: sink._frame_transforms(idx, ts, scene))
    legs = pw.encode_batch(ns, lambda idx, ts: sink._leg_states(idx, ts, batch.outputs, ~batch.valid))
    status = pw.encode_batch(ns, lambda idx, ts: sink._status(idx, ts, batch))
    inputs = pw.encode_batch(ns, lambda idx, ts: sink._inputs(idx, ts, batch.inputs))
    LegStates, PlatformStatus, PlatformInputs = (schemas.message_class(n) for n in
                                                 ("LegStates", "PlatformStatus", "PlatformInputs"))
    for k in range(batch.n):
        msg = FrameTransforms.FromString(tf[k])
        assert [(f.parent_frame_id, f.child_frame_id) for f in msg.transforms][:3] == [
            ("world", "platform"), ("base", "leg1"), ("leg1", "leg1_rod")]
        assert len(msg.transforms) == 13          # world -> base is constant: sent once, not per step
        plat = msg.transforms[0]
        assert plat.timestamp.ToNanoseconds() == ns[k]
        np.testing.assert_array_equal([plat.translation.x, plat.translation.y, plat.translation.z],
                                      batch.inputs[k, :3])
        q = [plat.rotation.x, plat.rotation.y, plat.rotation.z, plat.rotation.w]
        np.testing.assert_allclose(q, quaternions(rotation_matrices(batch.inputs[k:k + 1, 3:6]))[0], atol=1e-15)
        rod = msg.transforms[2]
        assert rod.child_frame_id == "leg1_rod" and rod.translation.z == scene.leg_length[k, 0]
        ls = LegStates.FromString(legs[k])
        assert ls.timestamp.ToNanoseconds() == ns[k]
        # legs by name, leg1 .. leg6 (LegStates' fields), each a LegState of its outputs
        np.testing.assert_array_equal([ls.leg1.actuator_force, ls.leg6.actuator_force],
                                      batch.outputs[k, rec.FORCE][[0, 5]])
        np.testing.assert_array_equal(schemas.leg_values(ls, "actuator_force"), batch.outputs[k, rec.FORCE])
        np.testing.assert_array_equal(schemas.leg_values(ls, "leg_rate"), batch.outputs[k, rec.RATE])
        np.testing.assert_array_equal(schemas.leg_values(ls, "joint_force_y"),
                                      batch.outputs[k, rec.JOINT_FORCE].reshape(6, 3)[:, 1])
        np.testing.assert_array_equal(schemas.leg_values(ls, "ujoint_moment_z"),
                                      batch.outputs[k, rec.UJOINT_MOMENT].reshape(6, 3)[:, 2])
        assert ls.held == (batch.fmi_status[k] > 1 or batch.status[k] != 0)    # as PlatformStatus.discarded
        st = PlatformStatus.FromString(status[k])
        assert st.status == batch.status[k] and st.fmi_status == batch.fmi_status[k]
        assert st.jacobian_cond == batch.outputs[k, rec.COND]
        assert st.discarded == (batch.fmi_status[k] > 1 or batch.status[k] != 0)   # status flags: outputs held
        pi = PlatformInputs.FromString(inputs[k])
        np.testing.assert_array_equal(pi.pose_ddot, batch.inputs[k, rec.POSE_DDOT])
        np.testing.assert_array_equal(pi.m_ext, batch.inputs[k, rec.M_EXT])


def test_quaternions_match_rotation_matrices():
    rng = np.random.default_rng(2)
    rpy = rng.uniform(-3, 3, size=(200, 3))
    R = rotation_matrices(rpy)
    q = quaternions(R)
    x, y, z, w = q.T
    back = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1).reshape(-1, 3, 3)
    np.testing.assert_allclose(back, R, atol=1e-12)
    for k in (0, 57, 199):
        np.testing.assert_allclose(R[k], sc.rotation_matrix(*rpy[k]), atol=1e-15)


def test_proto_source_renders_the_descriptor_the_files_carry():
    """The .proto text (python -m pipelines.schemas) lists every field of the stored descriptor with
    its number, type and the unit of its FMU variable."""
    from google.protobuf import descriptor_pb2

    from pipelines import schemas

    text = schemas.proto_source()
    fds = descriptor_pb2.FileDescriptorSet.FromString(schemas.file_descriptor_set())
    own = [f for f in fds.file if f.package == "stewart"][0]
    assert [m.name for m in own.message_type] == ["LegStates", "PlatformStatus", "PlatformInputs", "RobotDescription",
                                                  "LegState"]
    for msg in own.message_type:
        block = text.split(f"message {msg.name} {{", 1)[1].split("}", 1)[0]
        assert len(block.strip().splitlines()) == len(msg.field), msg.name
        for f in msg.field:
            assert f" {f.name} = {f.number};" in block, (msg.name, f.name)
    assert "LegState leg1 = 2;  // leg 1's outputs" in text and "LegState leg6 = 7;" in text
    assert "double actuator_force = 1;  // [N] actuator force of leg i" in text
    assert "double ujoint_moment_z = 10;  // [N.m]" in text
    assert "double jacobian_cond = 3;  // [1]" in text
    assert "uint32 fmi_status = 4;" in text and "bool discarded = 5;" in text
    assert "repeated double pose = 2;  // x, y, z, roll, pitch, yaw [m, m, m, rad, rad, rad]" in text


def test_compiled_packing_gives_the_rows_of_the_numpy_matrix():
    """pbwire's messages come from the compiled pipelines._pbpack; each must be the matching row of
    the numpy matrix, for layouts of every shape (no blocks, empty blocks, adjacent blocks, blocks
    from strided views) and row counts down to 0."""
    rng = np.random.default_rng(7)
    for n in (0, 1, 2, 7, 300):
        rows = pw.Rows(n)
        assert rows.messages() == [b""] * n
        rows.const(b"\x0a\x03abc")
        for _ in range(12):
            kind = rng.integers(0, 4)
            if kind == 0:
                rows.double(int(rng.integers(1, 15)), rng.normal(size=n))
            elif kind == 1:
                rows.packed_doubles(int(rng.integers(1, 15)), rng.normal(size=(n, 3)))
            elif kind == 2:
                wide = rng.integers(0, 256, (n, 11), dtype=np.uint8)
                rows.raw(wide[:, ::2])              # a strided view: packed from a contiguous copy
            else:
                rows.raw(np.zeros((n, 0), dtype=np.uint8)).const(bytes([int(rng.integers(0, 256))]))
        mat = rows.matrix()
        assert rows.messages() == [row.tobytes() for row in mat]


def test_compiled_packing_refuses_blocks_that_do_not_fit():
    from pipelines import _pbpack

    block = np.zeros((3, 4), dtype=np.uint8)
    assert _pbpack.pack(b"\x01" * 6, 3, [(2, 4, block)]) == [b"\x01\x01\x00\x00\x00\x00"] * 3
    import pytest

    with pytest.raises(ValueError, match="block 0 at offset 3, width 4, outside a row of 6 bytes"):
        _pbpack.pack(b"\x01" * 6, 3, [(3, 4, block)])
    with pytest.raises(ValueError, match="block 0 holds 12 bytes, not 2 rows of 4"):
        _pbpack.pack(b"\x01" * 6, 2, [(0, 4, block)])
    with pytest.raises(ValueError, match="n = -1 rows"):
        _pbpack.pack(b"", -1, [])
    with pytest.raises(TypeError):
        _pbpack.pack(b"", 1, [(0, 1)])
