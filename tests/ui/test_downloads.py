"""Log downloads through the real viser server: streamed part by part from disk (the bytes
arrive whole), one at a time per client, a client that stops reading never gets the whole
file queued, and a log still being written is sent as a valid snapshot copy."""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import mujoco
import pytest
import zstandard
from mcap.reader import make_reader

from app.config import Config, load, to_yaml
from app.engine.messages import Command, Reply, Snapshot
from app.recording import ProcessRecorder, read_log
from app.recording.sink import LogSink, LogSpec
from app.ui import downloads as dl
from app.ui.console import ConsoleServer, run_console
from tests._wait import wait_until
from tests.recording import synth
from tests.ui.raw_client import RawClient
from tests.ui.test_console import TOKEN
from tests.ui.tiny_model import tiny_testbed_xml

pytestmark = pytest.mark.realtime


class ReceivingClient(RawClient):
    """A RawClient that decodes viser's frames and keeps the file transfers it gets."""

    def __init__(self, port: int) -> None:
        self.starts: list[dict[str, Any]] = []
        self.parts: dict[str, dict[int, bytes]] = {}
        self.notifications: list[str] = []
        self.lock = threading.Lock()
        super().__init__(port)

    def _drain(self) -> None:
        dctx = zstandard.ZstdDecompressor()
        try:
            for frame in self.ws:
                assert isinstance(frame, bytes)
                n_raw = int.from_bytes(frame[:8], "little")
                n_comp = int.from_bytes(frame[8:16], "little")
                inner = dctx.decompress(frame[16 : 16 + n_comp], max_output_size=n_raw)
                for msg in msgspec.msgpack.decode(inner)["messages"]:
                    self._keep(msg)
        except Exception:  # noqa: BLE001 (connection closed)
            pass

    def _keep(self, msg: dict[str, Any]) -> None:
        with self.lock:
            if msg["type"] == "FileTransferStartDownload":
                self.starts.append(msg)
            elif msg["type"] == "FileTransferPart":
                self.parts.setdefault(msg["transfer_uuid"], {})[msg["part_index"]] = msg["content"]
            elif msg["type"] == "NotificationMessage":
                self.notifications.append(str(msg.get("props", msg)))

    def file(self, i: int = 0) -> tuple[str, bytes] | None:
        """(name, bytes) of the i-th download once every part arrived, else None."""
        with self.lock:
            if len(self.starts) <= i:
                return None
            start = self.starts[i]
            got = self.parts.get(start["transfer_uuid"], {})
            if len(got) < start["part_count"]:
                return None
            return start["filename"], b"".join(got[k] for k in range(start["part_count"]))


class LogsOnly:
    """The console's Engine protocol without an engine: only session logs to offer
    (the console test runs the real engine; downloads need none)."""

    def __init__(self) -> None:
        self.logs: list[Path] = []

    def send(self, cmd: Command) -> int:
        return 0

    def latest_snapshot(self) -> Snapshot | None:
        return None

    def replies(self) -> list[Reply]:
        return []

    def log_files(self) -> list[Path]:
        return list(self.logs)


@pytest.fixture
def console() -> Iterator[tuple[ConsoleServer, LogsOnly]]:
    cfg = load("astro_landing")
    eng = LogsOnly()
    model = mujoco.MjModel.from_xml_string(tiny_testbed_xml(cfg.robot.limbs.count))
    con = run_console(cfg, eng, "127.0.0.1", 0, token=TOKEN, model=model)
    yield con, eng
    con.stop()


def _finished_log(path: Path, n: int) -> Path:
    sink = LogSink(LogSpec.build(path, to_yaml(Config())))
    for r in synth.cycles(n):
        sink.write(r)
    sink.finish()
    return path


def _click(con: ConsoleServer, client: RawClient, cid: int, log_path: Path) -> None:
    """Offer ``log_path`` in the client's list, select it and press Download."""
    panel = con.panels[cid]
    con.engine.logs.append(log_path)  # type: ignore[attr-defined]
    wait_until(lambda: log_path.name in panel.logs.options)
    client.set_value(panel.logs._impl.uuid, log_path.name)
    wait_until(lambda: panel.logs.value == log_path.name)
    client.set_value(panel.download._impl.uuid, True)


def test_a_finished_log_arrives_whole_in_parts(
    console: tuple[ConsoleServer, LogsOnly], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A viewer's download of a finished log: several parts, reassembled byte-identical,
    under the log's name."""
    monkeypatch.setattr(dl, "PART_BYTES", 64 * 1024)
    con, _ = console
    log_path = _finished_log(tmp_path / "done.mcap", 400)
    client = ReceivingClient(con.port)
    cid = connect_as(con, client)
    _click(con, client, cid, log_path)
    wait_until(lambda: client.file() is not None)
    name, data = client.file()  # type: ignore[misc]
    assert name == "done.mcap" and data == log_path.read_bytes()
    assert client.starts[0]["part_count"] > 3
    client.close()


class StalledClient(RawClient):
    """A client that stops reading once connected (its socket buffers fill)."""

    def __init__(self, port: int) -> None:
        self.go = threading.Event()
        super().__init__(port)

    def _drain(self) -> None:
        self.go.wait()  # read nothing until the test ends


def connect_as(con: ConsoleServer, client: RawClient) -> int:
    before = set(con.panels)
    wait_until(lambda: set(con.panels) - before)
    return (set(con.panels) - before).pop()


def test_a_client_that_stops_reading_never_gets_the_file_queued(
    console: tuple[ConsoleServer, LogsOnly], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A client that reads nothing: parts are queued one at a time, so the download stops
    (after STALL_S without progress) with most of a 300-part file never read from disk;
    meanwhile a second download for the same client is refused."""
    monkeypatch.setattr(dl, "PART_BYTES", 64 * 1024)
    monkeypatch.setattr(dl, "STALL_S", 1.0)
    con, _ = console
    log_path = tmp_path / "big.mcap"  # ends in the MCAP magic: "finished", sent as it is
    log_path.write_bytes(dl._MAGIC + os.urandom(20 << 20) + dl._MAGIC)  # incompressible
    n_parts = -(-log_path.stat().st_size // dl.PART_BYTES)
    assert n_parts >= 300
    client = StalledClient(con.port)
    cid = connect_as(con, client)
    outcome: list[str] = []
    handle = con.server.get_clients()[cid]
    assert con.downloads.start(handle, log_path, outcome.append) is None
    assert "already running" in (con.downloads.start(handle, log_path) or "")
    wait_until(lambda: outcome, 120.0)
    assert "stopped after" in outcome[0]
    print(f"\nstalled client: {con.downloads.sent_parts} of {n_parts} parts queued")
    assert con.downloads.sent_parts < n_parts // 2
    assert not con.downloads.busy(cid)
    client.go.set()
    client.close()


def test_the_log_being_written_is_sent_as_a_valid_snapshot(
    console: tuple[ConsoleServer, LogsOnly], tmp_path: Path
) -> None:
    """A log still open (no footer): the client gets NAME-snapshot.mcap, a valid indexed
    MCAP file (CRC-checked reader, summary) holding the cycles written so far."""
    con, _ = console
    live = tmp_path / "live.mcap"
    recs = synth.cycles(300)
    rec = ProcessRecorder(live, to_yaml(Config()))
    try:
        for r in recs:
            rec.write_cycle(r)
        assert rec.flush_wait(timeout=120)
        wait_until(lambda: len(read_log(live).cycles()) == len(recs))
        assert not dl.is_finished(live)
        client = ReceivingClient(con.port)
        cid = connect_as(con, client)
        _click(con, client, cid, live)
        wait_until(lambda: client.file() is not None)
    finally:
        rec.close()
    name, data = client.file()  # type: ignore[misc]
    assert name == "live-snapshot.mcap"
    snap = tmp_path / name
    snap.write_bytes(data)
    with open(snap, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        n = sum(1 for _ in reader.iter_messages())
    assert summary is not None and summary.chunk_indexes and n > 0
    assert len(read_log(snap).cycles()) == len(recs)
    client.close()
