"""The recorder's live stream: a Foxglove WebSocket client sees the log's channels and
decodes their messages with the advertised schemas."""

from __future__ import annotations

import base64
import json
import struct
import time
from pathlib import Path
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

from app.config import Config, to_yaml
from app.recording import ProcessRecorder
from app.recording.live import LiveSpec
from tests.recording import synth

WAIT_S = 60.0
"""Bounded wait for conditions (the recorder process imports foxglove-sdk first)."""


def _wait(cond: Any, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _schema_class(name: str, data: bytes) -> Any:
    pool = descriptor_pool.DescriptorPool()
    for fp in descriptor_pb2.FileDescriptorSet.FromString(data).file:
        pool.Add(fp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def test_live_stream_advertises_channels_and_sends_decodable_messages(tmp_path: Path) -> None:
    """On an ephemeral port: the advertised channels are the logged topics (protobuf,
    with their schemas); a subscription to /controller/state receives messages that
    decode with the advertised schema to cycles that were written."""
    recs = synth.cycles(4000, seed=5)
    written: set[float] = set()
    spec = LiveSpec("127.0.0.1", 0)
    with ProcessRecorder(tmp_path / "l.mcap", to_yaml(Config()), live=spec) as rec:
        _wait(lambda: rec.live_port is not None, "the server")
        for r in recs[:3]:
            rec.write_cycle(r)
            written.add(r.t_s)
        assert rec.flush_wait(WAIT_S)
        url = f"ws://127.0.0.1:{rec.live_port}"
        with connect(
            url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=WAIT_S
        ) as ws:
            channels: dict[str, dict[str, Any]] = {}
            deadline = time.monotonic() + WAIT_S
            while "/controller/state" not in channels or "/tf" not in channels:
                assert time.monotonic() < deadline
                msg = ws.recv(timeout=WAIT_S)
                if isinstance(msg, str):
                    op = json.loads(msg)
                    if op.get("op") == "advertise":
                        channels.update({c["topic"]: c for c in op["channels"]})
            cs = channels["/controller/state"]
            assert (cs["encoding"], cs["schemaName"]) == ("protobuf", "mgemu.ControllerState")
            assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
            cls = _schema_class(cs["schemaName"], base64.b64decode(cs["schema"]))
            sub = {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": cs["id"]}]}
            ws.send(json.dumps(sub))
            got = None
            for r in recs[3:]:
                rec.write_cycle(r)
                written.add(r.t_s)
                try:
                    frame = ws.recv(timeout=0.001)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes) and frame[0] == 1:
                    sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
                    assert sub_id == 7
                    got = cls.FromString(frame[13:])
                    break
            assert got is not None, "no message arrived"
            assert got.t_s in written
            assert got.timestamp.seconds * 10**9 + got.timestamp.nanos == log_ns
