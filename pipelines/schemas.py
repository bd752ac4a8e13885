"""Protobuf schemas of the runner's own MCAP topics (package ``stewart``), built in code.

Why in code and not a .proto file: no protoc at build or run time; the descriptor below is the
single definition, serialised into the MCAP file as a FileDescriptorSet (what Foxglove and
mcap-protobuf-support decode with) and turned into Python classes for tests and tools.

Equivalent .proto::

    syntax = "proto3";
    package stewart;
    import "google/protobuf/timestamp.proto";
    // Per-leg FMU outputs of one step (leg i at index i-1).  SI units.
    message LegStates {
      google.protobuf.Timestamp timestamp = 1;
      repeated double actuator_force = 2;   // [N], positive extends the leg
      repeated double leg_length = 3;       // [m]
      repeated double leg_rate = 4;         // [m/s]
      repeated double leg_accel = 5;        // [m/s^2]
      repeated double joint_force_x = 6;    // [N] platform on leg at the S joint, world frame
      repeated double joint_force_y = 7;
      repeated double joint_force_z = 8;
      repeated double ujoint_moment_x = 9;  // [N m] base on leg through the U joint, world frame
      repeated double ujoint_moment_y = 10;
      repeated double ujoint_moment_z = 11;
    }
    // FMU status of one step.
    message PlatformStatus {
      google.protobuf.Timestamp timestamp = 1;
      uint32 status = 2;         // flags: 1 stroke limit, 2 near singular, 4 ill-conditioned, 8 invalid input
      double jacobian_cond = 3;  // 1-norm condition number of the scaled leg Jacobian [1]
      uint32 fmi_status = 4;     // fmi2DoStep return: 0 ok, 1 warning, 2 discard
      bool discarded = 5;        // outputs of this step are the last valid ones, not this pose's
    }
    // Inputs set at one communication point.
    message PlatformInputs {
      google.protobuf.Timestamp timestamp = 1;
      repeated double pose = 2;       // x, y, z [m], roll, pitch, yaw [rad]
      repeated double pose_dot = 3;   // [m/s, rad/s]
      repeated double pose_ddot = 4;  // [m/s^2, rad/s^2]
      repeated double f_ext = 5;      // [N], platform frame
      repeated double m_ext = 6;      // [N m], platform frame
    }
"""

from __future__ import annotations

from functools import cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, timestamp_pb2

from . import record as rec

PACKAGE = "stewart"
FILE_NAME = "stewart/stewart.proto"

_F = descriptor_pb2.FieldDescriptorProto
#: LegStates fields 2.. in order: the per-leg outputs of the interface table (record.LEG_COLUMNS)
LEG_STATES_FIELDS = tuple(name for name, _ in rec.LEG_COLUMNS)
#: PlatformInputs fields 2.. in order: the input groups of the interface table
INPUT_FIELDS = tuple(rec.INPUT_COLUMNS)


def _file_proto() -> descriptor_pb2.FileDescriptorProto:
    fp = descriptor_pb2.FileDescriptorProto(name=FILE_NAME, package=PACKAGE, syntax="proto3",
                                            dependency=["google/protobuf/timestamp.proto"])

    def message(name: str, fields: list[tuple[str, int, int, int]]) -> None:
        msg = fp.message_type.add(name=name)
        for fname, number, ftype, label in fields:
            f = msg.field.add(name=fname, number=number, type=ftype, label=label)
            if ftype == _F.TYPE_MESSAGE:
                f.type_name = ".google.protobuf.Timestamp"

    ts = ("timestamp", 1, _F.TYPE_MESSAGE, _F.LABEL_OPTIONAL)
    message("LegStates", [ts] + [(n, i + 2, _F.TYPE_DOUBLE, _F.LABEL_REPEATED)
                                 for i, n in enumerate(LEG_STATES_FIELDS)])
    message("PlatformStatus", [ts, ("status", 2, _F.TYPE_UINT32, _F.LABEL_OPTIONAL),
                               ("jacobian_cond", 3, _F.TYPE_DOUBLE, _F.LABEL_OPTIONAL),
                               ("fmi_status", 4, _F.TYPE_UINT32, _F.LABEL_OPTIONAL),
                               ("discarded", 5, _F.TYPE_BOOL, _F.LABEL_OPTIONAL)])
    message("PlatformInputs", [ts] + [(n, i + 2, _F.TYPE_DOUBLE, _F.LABEL_REPEATED)
                                      for i, n in enumerate(INPUT_FIELDS)])
    return fp


@cache
def file_descriptor_set() -> bytes:
    """Serialized FileDescriptorSet (timestamp.proto + stewart.proto): the MCAP schema data."""
    fds = descriptor_pb2.FileDescriptorSet()
    ts = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
    fds.file.append(ts)
    fds.file.append(_file_proto())
    return fds.SerializeToString()


@cache
def message_class(name: str) -> type:
    """Python class of ``stewart.<name>`` (for decoding in tests and tools)."""
    pool = descriptor_pool.DescriptorPool()
    fds = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set())
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}"))
