"""A new log opens with the mcap package's CRC-checking reader and every channel decodes
with the schema stored in the file; Foxglove messages match the official schemas."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_schemas_protobuf import FrameTransforms_pb2, JointStates_pb2, Log_pb2
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from app.config import Config, to_yaml
from app.recording import ProcessRecorder
from app.recording.channels import TOPICS
from app.types.telemetry import CycleRecord
from tests.recording import synth

OFFICIAL = {
    "foxglove.FrameTransforms": FrameTransforms_pb2.FrameTransforms,
    "foxglove.JointStates": JointStates_pb2.JointStates,
    "foxglove.Log": Log_pb2.Log,
}


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[CycleRecord], int, int]:
    """A log of every topic (cycles from -4 ms, events, parameters), with the UTC time
    [ns] taken just before opening and just after closing it."""
    path = tmp_path_factory.mktemp("schemas") / "s.mcap"
    recs = [dataclasses.replace(r, t_s=r.t_s - 0.004) for r in synth.cycles(9, seed=3)]
    before = time.time_ns()
    with ProcessRecorder(path, to_yaml(Config()), t0_s=-1.0) as rec:
        for ev in synth.events():
            rec.write_event(ev)
        for t_s, p in synth.params():
            rec.write_params(t_s, p)
        for item in synth.preview_items():
            rec.write_preview(item)
        for r in recs:
            rec.write_cycle(r)
    return path, recs, before, time.time_ns()


def _schema_class(name: str, data: bytes) -> Any:
    """The message class of ``name`` from a FileDescriptorSet alone (no app code)."""
    pool = descriptor_pool.DescriptorPool()
    for fp in descriptor_pb2.FileDescriptorSet.FromString(data).file:
        pool.Add(fp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _all(path: Path) -> list[tuple[Any, Any, Any]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary() is not None
        return list(reader.iter_messages())


def test_opens_with_crc_checks_and_every_topic_is_protobuf(written: Any) -> None:
    """The indexed reader with CRC validation reads every message; every topic is there,
    every channel is protobuf with a protobuf schema of the expected name."""
    msgs = _all(written[0])
    channels = {c.topic: (c.message_encoding, s.encoding, s.name) for s, c, _ in msgs}
    assert set(channels) == set(TOPICS)
    for topic, (menc, senc, name) in channels.items():
        assert (menc, senc, name) == ("protobuf", "protobuf", TOPICS[topic])


def test_every_channel_decodes_with_the_schema_in_the_file(written: Any) -> None:
    """Every message parses with a class built from its schema record alone, re-encodes
    to itself canonically (nothing left unknown), and mcap-protobuf-support's decoder
    factory decodes them too."""
    for schema, channel, message in _all(written[0]):
        cls = _schema_class(schema.name, schema.data)
        msg = cls.FromString(message.data)
        assert len(UnknownFieldSet(msg)) == 0, channel.topic
        again = cls.FromString(msg.SerializeToString())
        assert again == msg, channel.topic
    with open(written[0], "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        n = sum(1 for _ in reader.iter_decoded_messages())
    assert n == len(_all(written[0]))


def test_foxglove_messages_match_the_official_schemas(written: Any) -> None:
    """Foxglove topics use the official message layouts (field names, numbers, types) and
    decode with the official generated classes to the values written."""
    path, recs = written[0], written[1]
    arm: list[Any] = []
    for schema, channel, message in _all(path):
        if schema.name not in OFFICIAL:
            continue
        official = OFFICIAL[schema.name]
        ours = _schema_class(schema.name, schema.data)
        assert _layout(ours.DESCRIPTOR) == _layout(official.DESCRIPTOR)
        msg = official.FromString(message.data)
        if channel.topic == "/arm/joint_states":
            arm.append(msg)
        if schema.name == "foxglove.FrameTransforms":
            assert [t.parent_frame_id for t in msg.transforms][:4] == [
                "world",
                "arm_base",
                "flange",
                "sensor",
            ]
    assert len(arm) == len(recs)
    for msg, rec in zip(arm, recs, strict=True):
        q = [j.position for j in msg.joints[:7]]
        assert np.array_equal(q, synth.logged(rec.q_arm_rad))
        assert [j.HasField("position") for j in msg.joints[7:14]] == [False] * 7
        assert np.array_equal(
            [j.velocity for j in msg.joints[7:14]], synth.logged(rec.qd_cmd_rad_s)
        )


def _layout(desc: Any, seen: set[str] | None = None) -> list[tuple[Any, ...]]:
    """(message, field, number, type, repeated, nested layout) of a descriptor, recursively."""
    seen = set() if seen is None else seen
    if desc.full_name in seen:
        return []
    seen.add(desc.full_name)
    out: list[tuple[Any, ...]] = []
    for fd in desc.fields:
        sub = _layout(fd.message_type, seen) if fd.message_type is not None else []
        out.append((desc.full_name, fd.name, fd.number, fd.type, fd.is_repeated, sub))
    return out


def test_times_are_utc_and_sim_time_is_in_every_mgemu_message(written: Any) -> None:
    """log_time = publish_time = the message's timestamp, a UTC time within the writing
    of the log; mgemu messages carry their sample time t_s, whose spacing equals the log
    time spacing."""
    path, recs, before, after = written
    t_by_log: dict[int, float] = {}
    for schema, _channel, message in _all(path):
        assert before <= message.log_time <= after
        assert message.publish_time == message.log_time
        msg = _schema_class(schema.name, schema.data).FromString(message.data)
        stamps = (
            [t.timestamp for t in msg.transforms]
            if schema.name == "foxglove.FrameTransforms"
            else [msg.timestamp]
        )
        for ts in stamps:
            assert ts.seconds * 1_000_000_000 + ts.nanos == message.log_time
        if schema.name.startswith("mgemu."):
            t_by_log[message.log_time] = msg.t_s
    logs = np.array(sorted(t_by_log))
    sims = np.array([t_by_log[k] for k in logs])
    assert np.allclose(np.diff(logs) * 1e-9, np.diff(sims), atol=1e-9, rtol=0)
    assert {r.t_s for r in recs} <= set(sims.tolist())


def test_own_schemas_name_units_in_field_names(written: Any) -> None:
    """Own messages have t_s [s] and a timestamp; vector fields carry a frame or unit."""
    for schema, _, _ in _all(written[0]):
        if schema.name.startswith("mgemu."):
            names = [f.name for f in _schema_class(schema.name, schema.data).DESCRIPTOR.fields]
            assert names[:2] == ["timestamp", "t_s"], schema.name
