r"""CycleRecord / Event / parameters -> protobuf messages (bytes), one per topic.

Pure functions (no I/O): the recorder child calls them. Layouts are those of
app.recording.proto (field numbers read from the schemas); the bytes are written with
app.recording.wire. Quaternions are (w, x, y, z) in mgemu messages and (x, y, z, w) named
fields in Foxglove ones. ``ts`` is the encoded ``timestamp`` field (field 1 of every
message, and of foxglove.FrameTransform), the log time in UTC.

The /tf tree uses the measured end-tip pose T_W_B (forward kinematics, as in the record)
and the fixed mount chain flange F -> sensor S -> robot base B: S is ``sensor.height_m``
along F's z with F's orientation; B is ``robot.mount_length_m`` further, turned over,
R_F_B = Rx(pi) (the same chain as app/model/mount.py). So

    T_W_F = T_W_B T_B_F,  p_B_F = (0, 0, h_S + l_mount),  q_B_F = Rx(pi) = (0, 1, 0, 0).

Precision (the log's, see app.recording.proto): times are exact (``t_s`` float64, log
time int64 ns); every measured or simulated quantity is stored at float32 precision
(relative error <= 2**-24 = 6e-8): in mgemu's own messages as ``float`` fields, in
Foxglove's double fields (joint states, transforms) as doubles rounded to float32, whose
zero low mantissa bits zstd compresses. Controller ``extra`` values stay float64.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable, Mapping
from functools import cache
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from app.errors import RecordingError
from app.maths.rotations import quat_normalize
from app.recording import channels as ch
from app.recording import proto, wire
from app.recording.codec import encode
from app.types.execution import (
    LinkRecord,
    PlanComparisonRecord,
    PlanError,
    PlanSample,
    PlanVerdict,
)
from app.types.telemetry import BodyTruth, CycleRecord, Event

if TYPE_CHECKING:
    from app.config import Config

Msg = dict[str, Any]


class MountChain(NamedTuple):
    """Fixed offsets of the /tf tree [m]."""

    base_height_m: float
    """Arm base above W's origin."""
    sensor_height_m: float
    """Flange to the sensor's tool face, along F's z."""
    mount_length_m: float
    """Sensor tool face to the robot base B, along F's z."""

    @classmethod
    def from_config(cls, cfg: Config) -> MountChain:
        """Offsets of this configuration."""
        return cls(cfg.arm.base_height_m, cfg.sensor.height_m, cfg.robot.mount_length_m)


def time_ns(t_s: float, t0_s: float = 0.0, t0_utc_ns: int = 0) -> int:
    """Sample time [s] -> log time [ns]: t0_utc_ns + round((t_s - t0_s) * 1e9), where
    t0_utc_ns is the UTC time [ns since the epoch] given to sample time t0_s.

    RecordingError if t_s is not finite or earlier than t0_s (MCAP times are unsigned).
    """
    if not math.isfinite(t_s) or t_s < t0_s:
        raise RecordingError(
            f"sample time must be finite and >= t0_s = {t0_s} s, got {t_s!r} "
            "(pass ProcessRecorder(..., t0_s=<earliest time>) for logs that start earlier)"
        )
    return t0_utc_ns + round((t_s - t0_s) * 1e9)


def stamp(ns: int) -> bytes:
    """The ``timestamp`` field (number 1) of a log time [ns since the epoch]."""
    return wire.length_delimited(1, wire.timestamp(ns))


def _check_timestamp_fields() -> None:
    """Every message written has its timestamp as field 1 (``stamp`` relies on it)."""
    own = [m for m, f in proto.OWN_MESSAGES.items() if f[0][0] == "timestamp"]
    for msg, schema in (
        *((m, m) for m in own),
        ("foxglove.JointStates", None),
        ("foxglove.Log", None),
        ("foxglove.FrameTransform", "foxglove.FrameTransforms"),
    ):
        if proto.field_numbers(msg, schema)["timestamp"] != 1:  # pragma: no cover
            raise RecordingError(f"{msg}: timestamp is not field 1")


_check_timestamp_fields()
_FT = proto.field_numbers("foxglove.FrameTransform", "foxglove.FrameTransforms")
_FTS = proto.field_numbers("foxglove.FrameTransforms")["transforms"]
_JS = proto.field_numbers("foxglove.JointStates")["joints"]
_J = proto.field_numbers("foxglove.JointState", "foxglove.JointStates")
_LOG = proto.field_numbers("foxglove.Log")
_V3 = proto.field_numbers("foxglove.Vector3", "foxglove.FrameTransforms")
_Q = proto.field_numbers("foxglove.Quaternion", "foxglove.FrameTransforms")
_POSE = struct.Struct("<BBBdBdBdBBBdBdBdBd")
"""translation (Vector3 x, y, z) and rotation (Quaternion x, y, z, w) of a FrameTransform."""


def _own(name: str) -> dict[str, int]:
    return {f[0]: i for i, f in enumerate(proto.OWN_MESSAGES[name], 1)}


_CS = _own("mgemu.ControllerState")
_BT = _own("mgemu.BodyTruth")
_CT = _own("mgemu.Contacts")
_CSET = _own("mgemu.ContactSet")
_EV = _own("mgemu.Event")
_PAR = _own("mgemu.Parameters")
_WR = _own("mgemu.WrenchRaw")["wrench_S"]
_WC = _own("mgemu.WrenchCompensated")["wrench_comp_B_W"]
assert all(f[1][0] == "t_s" for f in proto.OWN_MESSAGES.values() if f[0][0] == "timestamp")


def _t(t_s: float) -> bytes:
    return wire.double(2, t_s)


@cache
def _frames(parent: str, child: str) -> bytes:
    return wire.string(_FT["parent_frame_id"], parent) + wire.string(_FT["child_frame_id"], child)


_K_T, _K_R = _FT["translation"] << 3 | wire.LEN, _FT["rotation"] << 3 | wire.LEN
_K_X, _K_Y, _K_Z = (_V3[a] << 3 | wire.I64 for a in "xyz")
_K_QX, _K_QY, _K_QZ, _K_QW = (_Q[a] << 3 | wire.I64 for a in "xyzw")


def _pose(p: Any, q_wxyz: Any) -> bytes:
    """translation (27 bytes) and rotation (36 bytes) fields of a FrameTransform (values
    taken as they are: round them with wire.as_float32 first, see the module docstring)."""
    return _POSE.pack(
        _K_T, 27, _K_X, p[0], _K_Y, p[1], _K_Z, p[2],
        _K_R, 36, _K_QX, q_wxyz[1], _K_QY, q_wxyz[2], _K_QZ, q_wxyz[3], _K_QW, q_wxyz[0],
    )  # fmt: skip


def _tf(ts: bytes, parent: str, child: str, pose: list[float]) -> bytes:
    """A FrameTransform of pose (x, y, z, qw, qx, qy, qz) [m]."""
    return wire.length_delimited(_FTS, ts + _frames(parent, child) + _pose(pose, pose[3:]))


_RX_PI = (0.0, 1.0, 0.0, 0.0)
_IDENT = (1.0, 0.0, 0.0, 0.0)


@cache
def _fixed_tfs(mount: MountChain) -> tuple[bytes, bytes, bytes]:
    """The bodies (after the timestamp) of the chain's fixed transforms: world -> arm_base,
    flange -> sensor, sensor -> astro_base (encoded once per mount)."""
    h, hs, lm = wire.as_float32(
        (mount.base_height_m, mount.sensor_height_m, mount.mount_length_m)
    ).tolist()
    return (
        _frames(ch.FRAME_WORLD, ch.FRAME_ARM_BASE) + _pose((0.0, 0.0, h), _IDENT),
        _frames(ch.FRAME_FLANGE, ch.FRAME_SENSOR) + _pose((0.0, 0.0, hs), _IDENT),
        _frames(ch.FRAME_SENSOR, ch.FRAME_ROBOT) + _pose((0.0, 0.0, lm), _RX_PI),
    )


def tf_bodies(rec: CycleRecord) -> tuple[str, ...]:
    """The frames of rec's bodies on /tf (truth/astro_base, reference/astro_base when present)."""
    return tuple(
        frame
        for frame, body in (
            (ch.FRAME_TRUTH_ROBOT, rec.truth),
            (ch.FRAME_REFERENCE_ROBOT, rec.reference),
        )
        if body is not None
    )


def tf_poses(rec: CycleRecord, mount: MountChain) -> np.ndarray:
    """The changing poses of /tf, rounded to float32: arm_base -> flange, then world -> each
    of tf_bodies(rec), each (x, y, z, qw, qx, qy, qz) [m]."""
    px, py, pz = np.asarray(rec.p_tip_W, dtype=float).tolist()
    qw, qx, qy, qz = np.asarray(rec.quat_W_tip, dtype=float).tolist()
    w, x, y, z = quat_normalize((qw, qx, qy, qz)).tolist()
    l_BF = mount.sensor_height_m + mount.mount_length_m
    # R_W_B (0, 0, l_BF): column z of quat_to_matrix(q_W_B), scaled
    d = (2 * (x * z + w * y) * l_BF, 2 * (y * z - w * x) * l_BF, (1 - 2 * (x * x + y * y)) * l_BF)
    q_W_F = (-qx, qw, qz, -qy)  # quat_mul(q_W_B, Rx(pi) = (0, 1, 0, 0)), written out
    p_A_F = (px + d[0], py + d[1], pz + d[2] - mount.base_height_m)
    bodies = [b for b in (rec.truth, rec.reference) if b is not None]
    poses: list[Any] = [p_A_F, q_W_F, *(a for b in bodies for a in (b.p_B_W, b.quat_W_B))]
    return wire.as_float32(np.concatenate(poses, axis=None))


def tf_message(rec: CycleRecord, ts: bytes, mount: MountChain) -> bytes:
    """foxglove.FrameTransforms: world -> arm_base -> flange -> sensor -> astro_base, plus
    world -> truth/astro_base and world -> reference/astro_base when present."""
    v = tf_poses(rec, mount).tolist()
    arm_base, sensor, robot = _fixed_tfs(mount)
    ld = wire.length_delimited
    out = [
        ld(_FTS, ts + arm_base),
        _tf(ts, ch.FRAME_ARM_BASE, ch.FRAME_FLANGE, v[0:7]),
        ld(_FTS, ts + sensor),
        ld(_FTS, ts + robot),
    ]
    for k, frame in enumerate(tf_bodies(rec), 1):
        out.append(_tf(ts, ch.FRAME_WORLD, frame, v[7 * k : 7 * k + 7]))
    return b"".join(out)


POSE_OFFSETS = tuple(struct.calcsize("<" + _POSE.format[1:k]) for k in (4, 6, 8, 18, 12, 14, 16))
"""Byte offsets in _pose's 63 bytes of x, y, z, qw, qx, qy, qz (the doubles of _POSE)."""


class _JointsTemplate:
    """The bytes of the repeated ``joints`` of a JointStates with fixed names and fields:
    everything but the doubles is constant, so one scatter of the values fills it."""

    def __init__(self, names: tuple[str, ...], fields: tuple[str, ...]) -> None:
        parts, slots, pos = [], [], 0
        for n in names:
            name = wire.string(_J["name"], n)
            size = len(name) + 9 * len(fields)
            head = wire.tag(_JS, wire.LEN) + wire.varint(size) + name
            parts.append(head)
            pos += len(head)
            for f in fields:
                parts.append(wire.tag(_J[f], wire.I64) + bytes(8))
                slots.append(pos + 1)
                pos += 9
        self.n_fields = len(fields)
        self.buf = np.frombuffer(bytearray(b"".join(parts)), dtype=np.uint8)
        field_major = np.asarray(slots).reshape(len(names), len(fields)).T.ravel()
        self.idx = (field_major[:, None] + np.arange(8)).ravel()
        """Byte positions of the doubles, field-major (field 0 of every joint, field 1...)."""

    def fill(self, values: list[Any]) -> bytes:
        v = values[0] if self.n_fields == 1 else np.concatenate(values)
        self.buf[self.idx] = wire.as_float32(v).view(np.uint8).ravel()
        return self.buf.tobytes()


@cache
def _joints_template(names: tuple[str, ...], fields: tuple[str, ...]) -> _JointsTemplate:
    return _JointsTemplate(names, fields)


def joints_field(names: tuple[str, ...], fields: tuple[str, ...], values: list[Any]) -> bytes:
    """The repeated ``joints`` of foxglove.JointStates: joint i has ``fields`` (e.g.
    ('position', 'velocity')) with values[k][i] for field k (one per name)."""
    if any(np.size(v) != len(names) for v in values):
        raise RecordingError(f"joint states: {len(names)} names, values of other lengths")
    return _joints_template(names, fields).fill(values)


_ARM = tuple(ch.ARM_JOINTS)
_ARM_CMD = tuple(f"{n}_cmd" for n in ch.ARM_JOINTS)
_ARM_TRUE = tuple(f"{n}_true" for n in ch.ARM_JOINTS)


def arm_joint_states(rec: CycleRecord, ts: bytes) -> bytes:
    """foxglove.JointStates: measured S1..W2 (position, velocity), then S1_cmd..W2_cmd
    (commanded velocity only), then S1_true..W2_true (true position, simulation only)."""
    parts = [
        ts,
        joints_field(_ARM, ("position", "velocity"), [rec.q_arm_rad, rec.qd_arm_rad_s]),
        joints_field(_ARM_CMD, ("velocity",), [rec.qd_cmd_rad_s]),
    ]
    if rec.q_arm_true_rad is not None:
        parts.append(joints_field(_ARM_TRUE, ("position",), [rec.q_arm_true_rad]))
    return b"".join(parts)


@cache
def limb_joint_names(n: int) -> tuple[str, ...]:
    """Names of ``n`` limb joints: L1_hip_yaw, L1_hip_pitch, L1_knee, L2_hip_yaw, ..."""
    k = len(ch.LIMB_JOINTS)
    return tuple(f"L{i // k + 1}_{ch.LIMB_JOINTS[i % k]}" for i in range(n))


def limb_joint_states(body: BodyTruth, ts: bytes) -> bytes:
    """foxglove.JointStates of the limb joint angles of a BodyTruth [rad]."""
    q = np.ravel(body.q_limbs_rad)
    return ts + joints_field(limb_joint_names(len(q)), ("position",), [q])


def body_truth(body: BodyTruth, ts: bytes, t_s: float) -> bytes:
    """mgemu.BodyTruth."""
    p = wire.packed_floats
    return b"".join(
        (
            ts,
            _t(t_s),
            p(_BT["p_B_W"], body.p_B_W),
            p(_BT["quat_W_B"], body.quat_W_B),
            p(_BT["twist_B_W"], body.twist_B_W),
            p(_BT["com_W"], body.com_W),
            p(_BT["vcom_W"], body.vcom_W),
        )
    )


def _contact_set(body: BodyTruth) -> bytes:
    f = np.reshape(body.foot_force_W, (-1, 3))
    flags = np.any(f != 0.0, axis=1).tolist()
    return wire.packed_floats(_CSET["foot_force_W"], f) + wire.packed_bools(
        _CSET["in_contact"], flags
    )


def contacts(rec: CycleRecord, ts: bytes) -> bytes:
    """mgemu.Contacts (only call when truth or reference is present)."""
    parts = [ts, _t(rec.t_s)]
    if rec.truth is not None:
        parts.append(wire.length_delimited(_CT["testbed"], _contact_set(rec.truth)))
    if rec.reference is not None:
        parts.append(wire.length_delimited(_CT["reference"], _contact_set(rec.reference)))
    return b"".join(parts)


@cache
def _extra_key(name: str) -> bytes:
    return wire.string(1, name) + b"\x11"


def _extra(extra: dict[str, float]) -> bytes:
    n = _CS["extra"]
    return b"".join(
        wire.length_delimited(n, _extra_key(k) + struct.pack("<d", float(v)))
        for k, v in extra.items()
    )


def controller_state(rec: CycleRecord, ts: bytes) -> bytes:
    """mgemu.ControllerState."""
    p = wire.packed_floats
    return b"".join(
        (
            ts,
            _t(rec.t_s),
            p(_CS["dx"], rec.dx),
            p(_CS["v"], rec.v),
            p(_CS["twist_cmd_W"], rec.twist_cmd_W),
            p(_CS["qd_cmd_rad_s"], rec.qd_cmd_rad_s),
            p(_CS["p_tip_W"], rec.p_tip_W),
            p(_CS["quat_W_tip"], rec.quat_W_tip),
            controller_suffix(rec),
        )
    )


def controller_suffix(rec: CycleRecord) -> bytes:
    """The last fields of mgemu.ControllerState: safety state and reason, ``extra``."""
    return (
        wire.string(_CS["safety_state"], rec.safety_state)
        + wire.string(_CS["safety_reason"], rec.safety_reason)
        + _extra(rec.extra)
    )


def cycle_messages(
    rec: CycleRecord, ns: int, mount: MountChain, skip: frozenset[str]
) -> list[tuple[str, bytes]]:
    """Every message of one cycle as (topic, message), leaving out the topics in ``skip``."""
    ts, t = stamp(ns), rec.t_s
    out: list[tuple[str, bytes]] = []
    if "/controller/state" not in skip:
        out.append(("/controller/state", controller_state(rec, ts)))
    if "/wrench/raw" not in skip:
        out.append(("/wrench/raw", ts + _t(t) + wire.packed_floats(_WR, rec.wrench_raw_S)))
    if "/wrench/compensated" not in skip:
        msg = ts + _t(t) + wire.packed_floats(_WC, rec.wrench_comp_B_W)
        out.append(("/wrench/compensated", msg))
    if "/arm/joint_states" not in skip:
        out.append(("/arm/joint_states", arm_joint_states(rec, ts)))
    if "/tf" not in skip:
        out.append(("/tf", tf_message(rec, ts, mount)))
    if (rec.truth is not None or rec.reference is not None) and "/contacts" not in skip:
        out.append(("/contacts", contacts(rec, ts)))
    bodies = (
        (rec.truth, "/truth/robot", "/robot/joint_states"),
        (rec.reference, "/reference/robot", "/reference/joint_states"),
    )
    for body, truth_topic, joints_topic in bodies:
        if body is None:
            continue
        if truth_topic not in skip:
            out.append((truth_topic, body_truth(body, ts, t)))
        if joints_topic not in skip and np.size(body.q_limbs_rad) > 0:
            out.append((joints_topic, limb_joint_states(body, ts)))
    return out


LOG_LEVEL_INFO, LOG_LEVEL_WARNING = 2, 3


def _json(data: Any) -> str:
    return encode(data).decode("utf-8")


def event_message(ev: Event, ts: bytes) -> bytes:
    """mgemu.Event (``data`` as JSON text; lossless for JSON-native data)."""
    return b"".join(
        (
            ts,
            _t(ev.t_s),
            wire.string(_EV["kind"], ev.kind),
            wire.string(_EV["message"], ev.message),
            wire.string(_EV["data_json"], _json(dict(ev.data))),
        )
    )


def log_message(ev: Event, ts: bytes) -> bytes:
    """foxglove.Log copy of an event, for Foxglove's Log panel (safety -> WARNING)."""
    level = LOG_LEVEL_WARNING if ev.kind == "safety" else LOG_LEVEL_INFO
    return b"".join(
        (
            ts,
            wire.enum(_LOG["level"], level),
            wire.string(_LOG["message"], f"[{ev.kind}] {ev.message}"),
            wire.string(_LOG["name"], "mgemu.engine"),
            wire.string(_LOG["file"], ""),
            wire.fixed32(_LOG["line"], 0),
        )
    )


def params_message(t_s: float, params: dict[str, Any], ts: bytes) -> bytes:
    """mgemu.Parameters (``params`` as JSON text)."""
    return ts + _t(t_s) + wire.string(_PAR["params_json"], _json(dict(params)))


PreviewItem = PlanSample | PlanError | LinkRecord | PlanVerdict | PlanComparisonRecord
"""A record of a plan's execution (the ``/preview/*`` channels)."""


def _nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


class PreviewChannel(NamedTuple):
    """What one ``/preview/*`` channel carries; its schema is ``channels.TOPICS[topic]``,
    written field by field in the schema's order (after ``timestamp`` and ``t_s``)."""

    record: type
    """The record type written on it."""
    world: str | None = None
    """The PlanSample world it carries (None: every record of ``record``)."""
    fields: Mapping[str, Callable[[Any], Any]] = MappingProxyType({})
    """Schema field -> its value from a record, where it is not the record's attribute
    of the same name."""


PREVIEW_CHANNELS: dict[str, PreviewChannel] = {
    **{
        f"/preview/predicted/{w}": PreviewChannel(PlanSample, world=w)
        for w in ("emulation", "reference")
    },
    "/preview/error": PreviewChannel(PlanError),
    "/preview/link": PreviewChannel(
        LinkRecord, fields={"step": lambda r: float(r.step), "delay_s": lambda r: _nan(r.delay_s)}
    ),
    "/preview/verdict": PreviewChannel(
        PlanVerdict, fields={"checks_json": lambda r: _json(list(r.checks))}
    ),
    "/preview/comparison": PreviewChannel(
        PlanComparisonRecord,
        fields={
            "link_json": lambda r: _json(dict(r.link)),
            "comparison_json": lambda r: _json(dict(r.comparison)),
            "extra_json": lambda r: _json(dict(r.extra)),
        },
    ),
}
"""Every ``/preview/*`` channel (channels.PREVIEW_TOPICS) and what it carries."""

_WRITERS: dict[tuple[str, bool], Callable[[int, Any], bytes]] = {
    ("string", False): wire.string,
    ("double", False): wire.double,
    ("double", True): wire.packed_doubles,
}


def _preview_encoder(
    topic: str, channel: PreviewChannel
) -> list[tuple[Callable[[int, Any], bytes], int, Callable[[Any], Any]]]:
    """(writer, field number, value of a record) of each field after ``t_s``."""
    schema = ch.TOPICS[topic]
    numbers = proto.field_numbers(schema)
    out = []
    for name, kind, repeated in proto.OWN_MESSAGES[schema][2:]:
        if (kind, repeated) not in _WRITERS:  # pragma: no cover - a schema change
            raise RecordingError(f"{topic}: no writer for field {name} ({kind})")
        value = channel.fields.get(name, operator.attrgetter(name))
        out.append((_WRITERS[kind, repeated], numbers[name], value))
    return out


_PREVIEW_TOPIC = {(c.record, c.world): t for t, c in PREVIEW_CHANNELS.items()}
_PREVIEW_ENCODERS = {t: _preview_encoder(t, c) for t, c in PREVIEW_CHANNELS.items()}


def preview_message(item: PreviewItem, ts: bytes) -> tuple[str, bytes]:
    """(topic, message) of one ``/preview/*`` record."""
    topic = _PREVIEW_TOPIC.get((type(item), getattr(item, "world", None)))
    if topic is None:
        raise RecordingError(f"not a /preview record: {item!r:.120}")
    body = (write(number, value(item)) for write, number, value in _PREVIEW_ENCODERS[topic])
    return topic, ts + _t(item.t_s) + b"".join(body)
