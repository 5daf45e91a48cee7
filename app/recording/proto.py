r"""Protobuf schemas of the session log: Foxglove's well-known ones and mgemu's own.

Well-known schemas (``foxglove.FrameTransforms``, ``foxglove.JointStates``, ``foxglove.Log``)
are taken from foxglove-sdk (``foxglove.messages.<Name>.get_schema()``: a serialized
FileDescriptorSet, exactly what Foxglove expects). mgemu's own messages are declared in
:data:`OWN_MESSAGES` (field name, type, repeated; field numbers are the positions, from 1)
and built into one proto3 file ``mgemu/messages.proto``, package ``mgemu``; each schema
record carries that file and google/protobuf/timestamp.proto, so Foxglove and any
protobuf reader decode every channel from the file alone.

Precision: times are float64 (``t_s``) or integers (``timestamp``); the measured and
simulated quantities of the per-cycle messages (wrenches, controller state, contacts,
body truth) are ``float`` (float32, relative precision 6e-8), far finer than what they
resolve: the F/T sensor's counts (~1e-3 of its range), encoder angles quantized to
~6e-6 rad, and the simulation's own integration and contact-solver error (1 ms steps).
Foxglove's schemas fix double fields; app.recording.messages rounds those values to
float32 too (a value beyond float32's range, |x| > 3.4e38, becomes +-inf). Plan records
(``/preview/*``) and ``extra`` stay float64. Logs written before
this had double fields under the same names: a reader decodes them with the file's own
schema records.

Units (the field names carry them; see app.types.telemetry.CycleRecord):

- ``t_s``: sample (simulation) time [s], in every mgemu message;
- ``timestamp``: log time, UTC (same as the MCAP log_time), in every message;
- wrenches [N, N m], positions [m], quaternions (w, x, y, z), twists [m/s, rad/s],
  joint velocities [rad/s], ``dx`` [m, rad], foot forces [N] (k feet x (x, y, z), flat);
- ``Event.data_json`` / ``Parameters.params_json``: JSON text of free-form data;
- a plan's execution: ``PlanSample`` (predicted B pose [m, w x y z] and velocity [m/s,
  rad/s] at plan time ``t_plan_s`` [s]), ``PlanError`` (executed minus predicted [m, rad,
  m/s, rad/s]), ``LinkPacket`` (``step``: the plan step, -1 for begin; ``delay_s`` [s], NaN
  when lost), ``PlanVerdict.checks_json`` and ``PlanComparison.*_json`` (JSON text).
"""

from __future__ import annotations

import warnings
from functools import cache
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, timestamp_pb2
from google.protobuf.descriptor import FieldDescriptor

from app.errors import RecordingError

ENCODING = "protobuf"
"""Message and schema encoding of every channel written now."""
WELL_KNOWN = ("foxglove.FrameTransforms", "foxglove.JointStates", "foxglove.Log")
TIMESTAMP = "google.protobuf.Timestamp"
MAP_STR_DOUBLE = "map<string,double>"
OWN_FILE = "mgemu/messages.proto"

_T = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "double": _T.TYPE_DOUBLE,
    "float": _T.TYPE_FLOAT,
    "string": _T.TYPE_STRING,
    "bool": _T.TYPE_BOOL,
}

OWN_MESSAGES: dict[str, tuple[tuple[str, str, bool], ...]] = {
    "mgemu.WrenchRaw": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("wrench_S", "float", True),
    ),
    "mgemu.WrenchCompensated": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("wrench_comp_B_W", "float", True),
    ),
    "mgemu.ControllerState": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("dx", "float", True),
        ("v", "float", True),
        ("twist_cmd_W", "float", True),
        ("qd_cmd_rad_s", "float", True),
        ("p_tip_W", "float", True),
        ("quat_W_tip", "float", True),
        ("safety_state", "string", False),
        ("safety_reason", "string", False),
        ("extra", MAP_STR_DOUBLE, False),
    ),
    "mgemu.ContactSet": (("foot_force_W", "float", True), ("in_contact", "bool", True)),
    "mgemu.Contacts": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("testbed", "mgemu.ContactSet", False),
        ("reference", "mgemu.ContactSet", False),
    ),
    "mgemu.BodyTruth": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("p_B_W", "float", True),
        ("quat_W_B", "float", True),
        ("twist_B_W", "float", True),
        ("com_W", "float", True),
        ("vcom_W", "float", True),
    ),
    "mgemu.Event": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("kind", "string", False),
        ("message", "string", False),
        ("data_json", "string", False),
    ),
    "mgemu.Parameters": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("params_json", "string", False),
    ),
    # a plan's execution (issue 13): the /preview/* channels
    "mgemu.PlanSample": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("world", "string", False),
        ("t_plan_s", "double", False),
        ("p_B_W", "double", True),
        ("quat_W_B", "double", True),
        ("v_B_W", "double", True),
        ("w_B_W", "double", True),
    ),
    "mgemu.PlanError": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("t_plan_s", "double", False),
        ("position_error_m", "double", False),
        ("attitude_error_rad", "double", False),
        ("velocity_error_m_s", "double", False),
        ("angular_velocity_error_rad_s", "double", False),
    ),
    "mgemu.LinkPacket": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("direction", "string", False),
        ("kind", "string", False),
        ("step", "double", False),
        ("status", "string", False),
        ("sent_s", "double", False),
        ("delay_s", "double", False),
    ),
    "mgemu.PlanVerdict": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("source", "string", False),
        ("verdict", "string", False),
        ("checks_json", "string", False),
    ),
    "mgemu.PlanComparison": (
        ("timestamp", TIMESTAMP, False),
        ("t_s", "double", False),
        ("plan", "string", False),
        ("status", "string", False),
        ("link_json", "string", False),
        ("comparison_json", "string", False),
        ("extra_json", "string", False),
    ),
}
"""mgemu's own messages: name -> (field, type, repeated); type is a scalar ('double',
'float', 'string', 'bool'), a message name or 'map<string,double>'."""


def _add_field(mt: Any, name: str, number: int, kind: str, repeated: bool) -> None:
    f = mt.field.add(name=name, number=number)
    f.label = _T.LABEL_REPEATED if repeated else _T.LABEL_OPTIONAL
    if kind in _SCALARS:
        f.type = _SCALARS[kind]
    elif kind == MAP_STR_DOUBLE:
        entry = mt.nested_type.add(name=name.title().replace("_", "") + "Entry")
        entry.options.map_entry = True
        entry.field.add(name="key", number=1, type=_T.TYPE_STRING, label=_T.LABEL_OPTIONAL)
        entry.field.add(name="value", number=2, type=_T.TYPE_DOUBLE, label=_T.LABEL_OPTIONAL)
        f.label, f.type = _T.LABEL_REPEATED, _T.TYPE_MESSAGE
        f.type_name = f".mgemu.{mt.name}.{entry.name}"
    else:
        f.type, f.type_name = _T.TYPE_MESSAGE, f".{kind}"


@cache
def own_file() -> descriptor_pb2.FileDescriptorProto:
    """The proto3 file of mgemu's own messages."""
    fp = descriptor_pb2.FileDescriptorProto(
        name=OWN_FILE,
        package="mgemu",
        syntax="proto3",
        dependency=["google/protobuf/timestamp.proto"],
    )
    for full, fields in OWN_MESSAGES.items():
        mt = fp.message_type.add(name=full.partition(".")[2])
        for i, (name, kind, repeated) in enumerate(fields, 1):
            _add_field(mt, name, i, kind, repeated)
    return fp


@cache
def schema_data(name: str) -> bytes:
    """Serialized FileDescriptorSet of schema ``name`` (the MCAP schema record's data)."""
    if name in WELL_KNOWN:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            import foxglove.messages as fm
        return bytes(getattr(fm, name.partition(".")[2]).get_schema().data)
    if name in OWN_MESSAGES:
        ts = descriptor_pb2.FileDescriptorProto()
        timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
        fds = descriptor_pb2.FileDescriptorSet(file=[ts, own_file()])
        return fds.SerializeToString(deterministic=True)
    known = ", ".join((*WELL_KNOWN, *OWN_MESSAGES))
    raise RecordingError(f"no protobuf schema {name!r}; known: {known}")


def message_class(name: str, data: bytes) -> Any:
    """The protobuf message class of ``name`` built from a FileDescriptorSet ``data`` alone
    (a fresh descriptor pool: what a reader of the file can do, no generated code)."""
    try:
        fds = descriptor_pb2.FileDescriptorSet.FromString(data)
        pool = descriptor_pool.DescriptorPool()
        for fp in fds.file:
            pool.Add(fp)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    except Exception as exc:
        raise RecordingError(f"schema {name!r}: not a usable FileDescriptorSet ({exc})") from None


@cache
def field_numbers(message: str, schema: str | None = None) -> dict[str, int]:
    """Field name -> number of ``message`` in the schema ``schema`` (default: the message),
    from the schema data this log writes."""
    cls = message_class(message, schema_data(schema or message))
    fields: list[FieldDescriptor] = list(cls.DESCRIPTOR.fields)
    return {fd.name: fd.number for fd in fields}


def to_dict(msg: Any) -> dict[str, Any]:
    """A decoded message as plain values: every field without presence (zeros too), fields
    with presence only when set; repeated -> lists, maps -> dicts, messages -> dicts."""
    out: dict[str, Any] = {}
    for fd in msg.DESCRIPTOR.fields:
        value = getattr(msg, fd.name)
        if fd.message_type is not None and fd.message_type.GetOptions().map_entry:
            vd = fd.message_type.fields_by_name["value"]
            out[fd.name] = (
                {k: to_dict(v) for k, v in value.items()} if vd.message_type else dict(value)
            )
        elif fd.is_repeated:
            out[fd.name] = [to_dict(v) for v in value] if fd.message_type else list(value)
        elif fd.message_type is not None:
            if msg.HasField(fd.name):
                out[fd.name] = to_dict(value)
        elif not fd.has_presence or msg.HasField(fd.name):
            out[fd.name] = value
    return out
