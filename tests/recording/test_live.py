"""The recorder's live stream: a Foxglove WebSocket client sees the log's channels and
decodes their messages with the advertised schemas."""

from __future__ import annotations

import base64
import json
import math
import struct
import time
from pathlib import Path
from typing import Any

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

from app.config import Config, to_yaml
from app.errors import RecordingError
from app.recording import ProcessRecorder
from app.recording.live import LiveSpec
from tests._wait import BOUND_S, wait_until
from tests.recording import synth

pytestmark = pytest.mark.realtime

WAIT_S = BOUND_S
"""Bounded wait for conditions (the recorder process imports foxglove-sdk first)."""


def _message(ws: Any, cls: Any, timeout_s: float) -> tuple[Any, int] | None:
    """The next /controller/state message of subscription 7 (decoded, log time [ns]) that
    arrives within timeout_s [s] of the last frame, else None."""
    while True:
        try:
            frame = ws.recv(timeout=timeout_s)
        except TimeoutError:
            return None
        if isinstance(frame, bytes) and frame[0] == 1:
            sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
            assert sub_id == 7
            return cls.FromString(frame[13:]), log_ns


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
        wait_until(lambda: rec.live_port is not None, what="the live server's port")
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
                got = _message(ws, cls, timeout_s=0.001)
                if got is not None:
                    break
            if got is None:  # a loaded machine: the child may still be publishing its backlog
                got = _message(ws, cls, timeout_s=WAIT_S)
            assert got is not None, f"no message arrived within {WAIT_S:g} s"
            got, log_ns = got
            assert got.t_s in written
            assert got.timestamp.seconds * 10**9 + got.timestamp.nanos == log_ns


def test_live_port_out_of_range_is_refused(tmp_path: Path) -> None:
    """A live port outside 0..65535 fails at construction, naming the range."""
    with pytest.raises(RecordingError, match="0..65535"):
        ProcessRecorder(tmp_path / "p.mcap", to_yaml(Config()), live=LiveSpec("127.0.0.1", 70000))


def test_cpu_s_counts_the_recorder_process(tmp_path: Path) -> None:
    """cpu_s is the recorder process's CPU time: finite, not decreasing while it writes,
    NaN once the process is gone."""
    rec = ProcessRecorder(tmp_path / "c.mcap", to_yaml(Config()))
    first = rec.cpu_s
    for r in synth.cycles(300, seed=2):
        rec.write_cycle(r)
    assert rec.flush_wait(WAIT_S)
    assert first >= 0.0 and rec.cpu_s >= first
    rec.close()
    assert math.isnan(rec.cpu_s)
