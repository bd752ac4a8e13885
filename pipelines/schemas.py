"""Protobuf schemas of the runner's own MCAP topics (package ``stewart``), built in code.

Why in code and not a .proto file: no protoc at build or run time; the descriptor below is the
single definition, serialised into the MCAP file as a FileDescriptorSet (what Foxglove and
mcap-protobuf-support decode with) and turned into Python classes for tests and tools.

The messages as .proto text (rendered from the descriptor, with each field's unit and meaning
from the interface table): ``python -m pipelines.schemas``.  Field numbers follow the interface
table's order, so a new output is a new field with no edit here; a reader decodes every file with
the schema stored in it.
"""

from __future__ import annotations

from functools import cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, timestamp_pb2

from fmu import stewart_platform_interface as interface
from stewart_core import vocabulary

from . import record as rec

PACKAGE = "stewart"
FILE_NAME = "stewart/stewart.proto"

_F = descriptor_pb2.FieldDescriptorProto
#: LegState fields 1.. in order: the per-leg outputs of the interface table (record.LEG_COLUMNS)
LEG_STATES_FIELDS = tuple(name for name, _ in rec.LEG_COLUMNS)
#: LegStates fields 2..7: one LegState per leg, named as the legs are everywhere (1..6, no index
#: from 0: ``/legs.leg1.actuator_force`` is leg 1's)
LEG_FIELDS = tuple(f"leg{n}" for n in range(1, 7))
#: PlatformInputs fields 2.. in order: the input groups of the interface table
INPUT_FIELDS = tuple(rec.INPUT_COLUMNS)
#: PlatformStatus fields 2.. in order: the FMU's status flags, the scalar Real outputs of the
#: interface table (record.SCALAR_COLUMNS), the fmi2DoStep status and whether the step was discarded
STATUS_FIELDS = ("status", *(name for name, _ in rec.SCALAR_COLUMNS), "fmi_status", "discarded")

#: Comments of the fields that are not FMU variables.
_NOTES = {
    "timestamp": "log time: run start + k h",
    "status": "FMU status flags: " + ", ".join(f"{f.bit} {f.label}" for f in vocabulary.STATUS_FLAGS),
    "fmi_status": "fmi2DoStep return: 0 ok, 1 warning, 2 discard",
    "discarded": "outputs of this step are the last valid ones, not this pose's",
    "data": "the platform's URDF (XML text, pipelines/urdf.py); Foxglove's URDF layer reads `data`",
    "held": "the values are the last valid ones, held by the FMU: not this pose's (as PlatformStatus.discarded)",
    "pose_ref": "[m, rad] x, y, z, roll, pitch, yaw: the commanded pose (the pose source's output)",
    "pose_plant": "[m, rad] x, y, z, roll, pitch, yaw: the plant's pose",
    "position_error_mm": "[mm] distance between the plant's and the commanded platform origin",
    "angle_error_deg": "[deg] largest |difference| of roll, pitch, yaw between the plant and the command",
    "leg_length_ref": "[m] the inverse FMU's leg length (the controller's reference)",
    "leg_length_plant": "[m] the plant's leg length",
    "feedforward": "[N] the feedforward part of the applied actuator force (feedforward_gain x inverse dynamics)",
    "feedback": "[N] the controller's PD force",
    "total": "[N] the actuator force applied to the plant (feedforward + feedback)",
    "status_inverse": "the inverse FMU's status flags",
    "status_plant": "the plant FMU's status flags",
}

#: The messages: name -> (what one message is, its fields in number order from 1)
MESSAGES = {
    "LegStates": ("per-leg FMU outputs of one step, a LegState per leg", ("timestamp", *LEG_FIELDS, "held")),
    "PlatformStatus": ("FMU status of one step", ("timestamp", *STATUS_FIELDS)),
    "PlatformInputs": ("inputs set at one communication point", ("timestamp", *INPUT_FIELDS)),
    "RobotDescription": ("the robot description, once at the start (/robot_description)", ("data",)),
    "LegState": ("the FMU outputs of one leg at one step", LEG_STATES_FIELDS),
}


#: The messages of a system run's MCAP (pipelines/system_log.py), in their own file stewart/system.proto.
SYSTEM_FILE_NAME = "stewart/system.proto"
SYSTEM_MESSAGES = {
    "SystemPoses": ("commanded and plant pose of one communication point, and the tracking errors",
                    ("timestamp", "pose_ref", "pose_plant", "position_error_mm", "angle_error_deg")),
    "SystemLegs": ("per leg at one communication point: the lengths and the actuator force split, a SystemLeg per leg",
                   ("timestamp", *LEG_FIELDS)),
    "SystemLeg": ("one leg at one communication point",
                  ("leg_length_ref", "leg_length_plant", "feedforward", "feedback", "total")),
    "SystemStatus": ("the status of both FMUs at one communication point", ("timestamp", "status_inverse",
                                                                           "status_plant")),
}


#: The messages with a field per leg (leg1..leg6) -> the message of one leg.
_LEG_MESSAGE = {"LegStates": "LegState", "SystemLegs": "SystemLeg"}


def _type_of(message: str, name: str) -> tuple[int, int]:
    """(type, label) of a field."""
    if name in ("position_error_mm", "angle_error_deg"):
        return _F.TYPE_DOUBLE, _F.LABEL_OPTIONAL
    if name in ("status_inverse", "status_plant"):
        return _F.TYPE_UINT32, _F.LABEL_OPTIONAL
    if name == "timestamp" or (message in _LEG_MESSAGE and name in LEG_FIELDS):
        return _F.TYPE_MESSAGE, _F.LABEL_OPTIONAL
    if message in _LEG_MESSAGE.values():
        return _F.TYPE_DOUBLE, _F.LABEL_OPTIONAL
    if message == "RobotDescription":
        return _F.TYPE_STRING, _F.LABEL_OPTIONAL
    if message == "LegStates" and name == "held":     # for a plot filter: /legs{held==false}
        return _F.TYPE_BOOL, _F.LABEL_OPTIONAL
    if message == "PlatformStatus":
        return {"status": _F.TYPE_UINT32, "fmi_status": _F.TYPE_UINT32,
                "discarded": _F.TYPE_BOOL}.get(name, _F.TYPE_DOUBLE), _F.LABEL_OPTIONAL
    return _F.TYPE_DOUBLE, _F.LABEL_REPEATED


def _file_proto(system: bool = False) -> descriptor_pb2.FileDescriptorProto:
    """stewart.proto (a run's messages) or, with ``system``, stewart/system.proto (a system run's)."""
    fp = descriptor_pb2.FileDescriptorProto(name=SYSTEM_FILE_NAME if system else FILE_NAME, package=PACKAGE,
                                            syntax="proto3", dependency=["google/protobuf/timestamp.proto"])
    for mname, (_, fields) in (SYSTEM_MESSAGES if system else MESSAGES).items():
        msg = fp.message_type.add(name=mname)
        for number, fname in enumerate(fields, start=1):
            ftype, label = _type_of(mname, fname)
            f = msg.field.add(name=fname, number=number, type=ftype, label=label)
            if ftype == _F.TYPE_MESSAGE:
                f.type_name = (".google.protobuf.Timestamp" if fname == "timestamp"
                               else f".{PACKAGE}.{_LEG_MESSAGE[mname]}")
    return fp


def _field_note(name: str) -> str:
    """Unit and meaning of a field, from the interface table (``joint_force_x`` is ``joint_force``'s x)."""
    if name in _NOTES:
        return _NOTES[name]
    if name in LEG_FIELDS:
        return f"leg {name[3:]}'s outputs"
    base, axis = (name[:-2], name[-1]) if name[-2:] in ("_x", "_y", "_z") else (name, "")
    for o in interface.OUTPUTS:
        if o.name == base:
            return f"[{o.unit}] " + o.description.format(i="i", ax=axis)
    inputs = [v for v in interface.variables() if v.causality == "input" and interface.input_group(v.name) == base]
    return (", ".join(v.name.split(".", 1)[1] for v in inputs) + " [" + ", ".join(v.unit for v in inputs) + "]"
            + (", platform frame" if base in ("f_ext", "m_ext") else ""))


def proto_source() -> str:
    """The messages as .proto text, rendered from the descriptor that the MCAP files carry."""
    names = {_F.TYPE_DOUBLE: "double", _F.TYPE_UINT32: "uint32", _F.TYPE_BOOL: "bool", _F.TYPE_STRING: "string"}
    lines = ['syntax = "proto3";', f"package {PACKAGE};", 'import "google/protobuf/timestamp.proto";', ""]
    for msg in [*_file_proto().message_type, *_file_proto(system=True).message_type]:
        lines.append(f"// {({**MESSAGES, **SYSTEM_MESSAGES})[msg.name][0]}")
        lines.append(f"message {msg.name} {{")
        for f in msg.field:
            rep = "repeated " if f.label == _F.LABEL_REPEATED else ""
            kind = f.type_name.lstrip(".").removeprefix(f"{PACKAGE}.") if f.type == _F.TYPE_MESSAGE else names[f.type]
            lines.append(f"  {rep}{kind} {f.name} = {f.number};  // {_field_note(f.name)}")
        lines.append("}")
    return "\n".join(lines) + "\n"


def leg_values(msg, name: str) -> list:
    """The six values of the per-leg field ``name`` of a decoded LegStates (or SystemLegs)
    message, legs 1..6: ``[msg.leg1.<name>, ..., msg.leg6.<name>]``."""
    return [getattr(getattr(msg, leg), name) for leg in LEG_FIELDS]


@cache
def file_descriptor_set(system: bool = False) -> bytes:
    """Serialized FileDescriptorSet (timestamp.proto + stewart.proto, or with ``system`` + its
    stewart/system.proto): the MCAP schema data."""
    fds = descriptor_pb2.FileDescriptorSet()
    ts = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
    fds.file.append(ts)
    fds.file.append(_file_proto(system))
    return fds.SerializeToString()


@cache
def message_class(name: str) -> type:
    """Python class of ``stewart.<name>`` (for decoding in tests and tools)."""
    pool = descriptor_pool.DescriptorPool()
    fds = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set(name in SYSTEM_MESSAGES))
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}"))


if __name__ == "__main__":
    print(proto_source(), end="")
