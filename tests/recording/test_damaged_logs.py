"""Logs whose writer never finished, or that were cut, read back an exact prefix; files
that are not logs are refused; a closed recorder refuses writes."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from app.cli import main
from app.config import Config, to_yaml
from app.errors import RecordingError
from app.recording import ProcessRecorder, export_csv, read_log
from app.recording.recover import recover
from app.recording.sink import FLUSH_S
from app.types.telemetry import CycleRecord
from tests._wait import wait_until
from tests.recording import synth


def test_write_after_close_is_refused(tmp_path: Path) -> None:
    """Writing to a closed recorder raises RecordingError (a second close is harmless)."""
    rec = ProcessRecorder(tmp_path / "c.mcap", to_yaml(Config()))
    rec.close()
    rec.close()
    with pytest.raises(RecordingError, match="closed"):
        rec.write_cycle(synth.cycles(1)[0])


def _assert_prefix(log_path: Path, recs: list[CycleRecord], whole: bool = False) -> int:
    """The log holds the first k cycles exactly (0 < k < len(recs), or k == len(recs) if
    ``whole``); return k."""
    log = read_log(log_path)
    assert log.truncated
    assert log.config == Config()
    c = log.cycles()
    k = len(c)
    assert k == len(recs) if whole else 0 < k < len(recs)
    np.testing.assert_array_equal(c.t_s, [r.t_s for r in recs[:k]])
    np.testing.assert_array_equal(
        c.wrench_comp_B_W, synth.logged([r.wrench_comp_B_W for r in recs[:k]])
    )
    return k


@pytest.fixture(scope="module")
def many() -> list[CycleRecord]:
    # enough cycles for several chunks: one closes every FLUSH_S of sample time (1 ms a cycle)
    return synth.cycles(round(3.5 * FLUSH_S * 1000))


def test_log_of_a_writer_that_never_finished_is_readable(
    tmp_path: Path, many: list[CycleRecord]
) -> None:
    """A copy of the file taken while the writer is still open (no summary, no footer)
    reads back an exact prefix, and once the writer is idle for FLUSH_S every cycle (the
    open chunk is closed on time, not only when full)."""
    live, copy = tmp_path / "live.mcap", tmp_path / "died.mcap"
    with ProcessRecorder(live, to_yaml(Config())) as rec:
        for r in many:
            rec.write_cycle(r)
        assert rec.flush_wait(timeout=60)
        shutil.copy(live, copy)
        _assert_prefix(copy, many, whole=len(read_log(copy).cycles()) == len(many))

        def whole() -> bool:
            shutil.copy(live, copy)  # what a kill -9 now would leave
            return len(read_log(copy).cycles()) == len(many)

        wait_until(whole, what="every cycle in the file of a writer left open", poll_s=0.05)
    _assert_prefix(copy, many, whole=True)


@pytest.mark.parametrize("fraction", [0.37, 0.81])
def test_log_cut_mid_record_is_readable(
    tmp_path: Path, many: list[CycleRecord], fraction: float
) -> None:
    """A finished log cut at an arbitrary byte reads back an exact prefix of the cycles."""
    full = tmp_path / "full.mcap"
    with ProcessRecorder(full, to_yaml(Config())) as rec:
        for r in many:
            rec.write_cycle(r)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    _assert_prefix(cut, many)


def test_a_file_that_is_not_mcap_is_refused(tmp_path: Path) -> None:
    """Opening a non-MCAP file raises RecordingError naming the file."""
    path = tmp_path / "notes.mcap"
    path.write_text("not a log")
    with pytest.raises(RecordingError, match="notes.mcap"):
        read_log(path)


def test_a_log_without_cycles_has_events_but_no_cycles(tmp_path: Path) -> None:
    """A log with only events opens; cycles() raises RecordingError saying there are none."""
    with ProcessRecorder(tmp_path / "e.mcap", to_yaml(Config())) as rec:
        rec.write_event(synth.events()[0])
    log = read_log(tmp_path / "e.mcap")
    assert log.events == synth.events()[:1]
    with pytest.raises(RecordingError, match="no control cycles"):
        log.cycles()


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of every chunk of a finished log, from its index."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


@pytest.fixture(scope="module")
def full_log(tmp_path_factory: pytest.TempPathFactory, many: list[CycleRecord]) -> Path:
    path = tmp_path_factory.mktemp("full") / "full.mcap"
    with ProcessRecorder(path, to_yaml(Config())) as rec:
        for r in many:
            rec.write_cycle(r)
    assert len(_chunk_offsets(path)) >= 4
    return path


def _flip(src: Path, dst: Path, positions: list[int]) -> None:
    data = bytearray(src.read_bytes())
    for i in positions:
        data[i] ^= 0xFF
    dst.write_bytes(bytes(data))


def _assert_subset(log_path: Path, recs: list[CycleRecord]) -> np.ndarray:
    """Every cycle read is the original cycle of that index, bit for bit at the log's
    precision; the indices."""
    c = read_log(log_path).cycles()
    idx = np.asarray(c.cycle, dtype=int)
    np.testing.assert_array_equal(c.t_s, [recs[i].t_s for i in idx])
    np.testing.assert_array_equal(c.dx, synth.logged([recs[i].dx for i in idx]))
    return idx


def test_a_damaged_chunk_is_skipped_and_reading_goes_on(
    tmp_path: Path, full_log: Path, many: list[CycleRecord]
) -> None:
    """Bytes flipped inside a middle chunk: that chunk is skipped (CRC), the chunks after
    it still read, every cycle read is exact, and the log says it is damaged."""
    (off, length), *_ = _chunk_offsets(full_log)[2:]
    bad = tmp_path / "bad.mcap"
    _flip(full_log, bad, [off + length // 2, off + length // 2 + 7])
    log = read_log(bad)
    assert log.damaged and not log.truncated and not log.complete
    assert "damaged (1 unreadable records" in log.describe()
    idx = _assert_subset(bad, many)
    assert 0 < len(idx) < len(many) and idx[-1] == len(many) - 1  # the end is there


def test_a_damaged_record_length_is_resynchronised(
    tmp_path: Path, full_log: Path, many: list[CycleRecord]
) -> None:
    """A chunk whose length field is garbage: the reader finds the next chunk that reads
    with a valid CRC and goes on from there."""
    off, _ = _chunk_offsets(full_log)[1]
    bad = tmp_path / "len.mcap"
    _flip(full_log, bad, [off + 5, off + 6])  # high bytes of the 8-byte length
    log = read_log(bad)
    assert log.damaged and log.read_stats.skipped_bytes > 0
    idx = _assert_subset(bad, many)
    assert idx[-1] == len(many) - 1


def test_channels_survive_a_damaged_first_chunk(
    tmp_path: Path, full_log: Path, many: list[CycleRecord]
) -> None:
    """The chunk holding every channel record is damaged: the channels are rebuilt from
    their mgemu.channel.<id> metadata, so the later chunks' messages still read."""
    off, length = _chunk_offsets(full_log)[0]
    bad = tmp_path / "first.mcap"
    _flip(full_log, bad, [off + length - 20])
    log = read_log(bad)
    assert log.damaged and log.read_stats.orphan_messages == 0
    idx = _assert_subset(bad, many)
    assert idx[0] > 0 and idx[-1] == len(many) - 1


def test_a_channel_without_its_schema_record_decodes_with_the_shipped_schema(
    full_log: Path,
) -> None:
    """A channel whose schema record is lost (only its mgemu.channel.<id> metadata left)
    decodes with this version's schema of that name, to the same message."""
    from app.recording.reader import _decoder

    log = read_log(full_log)
    found = log.read_stats
    chan = next(c for c in found.channels.values() if c.topic == "/controller/state")
    with_schema = _decoder({}, chan, found)
    lost = dataclasses.replace(found, schemas={})
    without = _decoder({}, chan, lost)
    with open(full_log, "rb") as f:
        _, _, m = next(make_reader(f).iter_messages(topics=["/controller/state"]))
    assert without(m.data) == with_schema(m.data)


def test_recover_writes_a_valid_indexed_copy_of_a_cut_log(tmp_path: Path, full_log: Path) -> None:
    """mgemu recover of a log cut mid-chunk: the copy opens in the mcap package's indexed
    reader with CRC checks, has a summary (statistics, chunk indexes) and holds exactly
    the messages readable in the cut file."""
    data = full_log.read_bytes()
    cut, out = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    assert main(["recover", str(cut), "--out", str(out)]) == 0
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        got = [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]
    assert summary.chunk_indexes and summary.statistics.message_count == len(got)
    want = read_log(cut)
    assert len(got) == want.read_stats.messages
    back = read_log(out)
    assert back.complete and not back.truncated
    np.testing.assert_array_equal(back.cycles().t_s, want.cycles().t_s)
    assert back.config == Config() and back.metadata["mgemu.recovered"]["source"] == "cut.mcap"


def test_export_says_a_log_is_cut_and_fails_when_nothing_is_readable(
    tmp_path: Path, full_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """mgemu export of a cut log warns on stderr how much was read (exit 0); of a file
    with no readable message it exits 2 saying so; recover refuses it too."""
    data = full_log.read_bytes()
    cut, tiny = tmp_path / "cut.mcap", tmp_path / "tiny.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert main(["export", str(cut), "--csv", str(tmp_path / "csv")]) == 0
    err = capsys.readouterr().err
    assert "is truncated" in err and "cycles" in err and "bytes" in err
    tiny.write_bytes(data[: _chunk_offsets(full_log)[0][0] + 40])
    assert main(["export", str(tiny), "--csv", str(tmp_path / "csv2")]) == 2
    assert "nothing readable" in capsys.readouterr().err
    assert main(["recover", str(tiny), "--out", str(tmp_path / "t.mcap")]) == 2
    assert not (tmp_path / "t.mcap").exists()


@pytest.mark.parametrize("seed", range(12))
def test_random_damage_reads_exact_cycles_or_fails_cleanly(
    tmp_path: Path, full_log: Path, many: list[CycleRecord], seed: int
) -> None:
    """Random bytes overwritten (1..11) and, for odd seeds, a random cut: reading,
    exporting and recovering either work, every cycle read being exact, or raise
    RecordingError; never another exception."""
    rng = np.random.default_rng(seed)
    data = bytearray(full_log.read_bytes())
    for i in rng.integers(8, len(data), int(rng.integers(1, 12))):
        data[i] = int(rng.integers(0, 256))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data[: int(rng.integers(8, len(data)))] if seed % 2 else data))
    try:
        log = read_log(bad)
        assert not log.complete or log.read_stats.messages
        c = log.cycles()
        idx = np.asarray(c.cycle, dtype=int)
        np.testing.assert_array_equal(c.dx, synth.logged([many[i].dx for i in idx]))
        export_csv(bad, tmp_path / "csv")
        recover(bad, tmp_path / "fixed.mcap")
    except RecordingError:
        pass  # a clean refusal (e.g. no control cycle left) is a valid outcome
