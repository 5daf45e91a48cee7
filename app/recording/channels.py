"""The session log's channels: topic -> schema name.

Well-known Foxglove schemas (``foxglove.*``, from foxglove-sdk) are used where one fits, so
a log opens in Foxglove with no conversion; the rest are mgemu's own protobuf messages
(app.recording.proto). Every channel uses message and schema encoding ``protobuf``; logs of
earlier versions used ``json`` / ``jsonschema`` and still read (app.recording.reader).
"""

from __future__ import annotations

from app.recording import proto

MESSAGE_ENCODING = proto.ENCODING
SCHEMA_ENCODING = proto.ENCODING
JSON_ENCODING = "json"
"""Message encoding of logs written before protobuf (read only)."""

CONFIG_METADATA = "mgemu.config"
"""Metadata record holding the resolved config YAML under key 'yaml'."""
SESSION_METADATA = "mgemu.session"
"""Metadata record: start_time_utc, version, rig, experiment (+ the caller's pairs)."""
TIME_METADATA = "mgemu.time"
"""Metadata record: key 't0_s' (repr of a float) and key 't0_utc_ns' (an integer): the
sample time [s] t0_s has log time t0_utc_ns [ns since the epoch, UTC], so
log_time = t0_utc_ns + round((t_s - t0_s) * 1e9). Logs before protobuf have no
't0_utc_ns' (their log time 0 was sample time t0_s)."""
CHANNEL_METADATA_PREFIX = "mgemu.channel."
"""Metadata ``mgemu.channel.<id>`` = {topic, schema_id, schema_name}, written outside any
chunk when the channel is registered: a reader can rebuild a channel whose record was in a
damaged chunk (app.recording.scan)."""
CONFIG_ATTACHMENT = "config.yaml"
"""Attachment with the same YAML (media type application/yaml)."""

ARM_JOINTS = ("S1", "S2", "S3", "E1", "E2", "W1", "W2")
"""PA10-7C joint names, base to flange."""
LIMB_JOINTS = ("hip_yaw", "hip_pitch", "knee")
"""Joint names of one ASTRO limb; limb i's joints are L<i>_hip_yaw, L<i>_hip_pitch, ..."""

FRAME_WORLD = "world"
FRAME_ARM_BASE = "arm_base"
FRAME_FLANGE = "flange"
FRAME_SENSOR = "sensor"
FRAME_ROBOT = "astro_base"
FRAME_TRUTH_ROBOT = "truth/astro_base"
FRAME_REFERENCE_ROBOT = "reference/astro_base"

TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransforms",
    "/arm/joint_states": "foxglove.JointStates",
    "/wrench/raw": "mgemu.WrenchRaw",
    "/wrench/compensated": "mgemu.WrenchCompensated",
    "/controller/state": "mgemu.ControllerState",
    "/contacts": "mgemu.Contacts",
    "/truth/robot": "mgemu.BodyTruth",
    "/robot/joint_states": "foxglove.JointStates",
    "/reference/robot": "mgemu.BodyTruth",
    "/reference/joint_states": "foxglove.JointStates",
    "/events": "mgemu.Event",
    "/log": "foxglove.Log",
    "/parameters": "mgemu.Parameters",
}
"""Every topic the recorder writes, with its schema name."""

CYCLE_TOPICS = tuple(t for t in TOPICS if t not in ("/events", "/log", "/parameters"))
"""Topics written from a CycleRecord (``decimate`` may thin out all but the backbone)."""
BACKBONE_TOPIC = "/controller/state"
"""Written every cycle, never decimated: the reader aligns the other cycle topics on it."""


def schema_bytes(schema_name: str) -> bytes:
    """The schema record's data of ``schema_name`` (a serialized FileDescriptorSet)."""
    return proto.schema_data(schema_name)
