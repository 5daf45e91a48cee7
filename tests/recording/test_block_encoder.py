"""Cycles written from ring rows at once (LogSink.write_rows, app.recording.block_encoder)
give the very file of the records written one by one (LogSink.write)."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from app.config import Config, to_yaml
from app.recording import proto
from app.recording import ring as rg
from app.recording import sink as sk
from app.recording.block_encoder import stamp_bytes, stamps
from app.recording.messages import stamp
from app.types.telemetry import CycleRecord
from tests.recording import synth


def _records(seed: int) -> list[CycleRecord]:
    """900 cycles (0.9 s at 1 ms): runs of one layout (truth / reference / true arm
    angles present or not, 0 to 6 feet, no extra), safety strings changing every cycle,
    non-finite and out-of-float32-range values."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(900):
        run = i // 40
        rec = synth.cycle(rng, i, truth=run % 2 == 0, reference=run % 3 == 0)
        if run % 5 == 4:
            rec = dataclasses.replace(rec, q_arm_true_rad=None, extra={})
        if rec.truth is not None and run % 4 == 1:
            rec = dataclasses.replace(rec, truth=synth.body(rng, n_feet=run % 7))
        if i % 9 == 4:
            rec = synth.non_finite(rec)
        out.append(rec)
    return out


def _rows(recs: list[CycleRecord]) -> tuple[list[tuple[rg.RowLayout, np.ndarray]], dict]:
    """Each record's ring body (as ProcessRecorder.write_cycle packs it) and the strings."""
    codes: dict[str, int] = {}
    packers: dict[tuple, tuple[rg.RowLayout, rg.Packer]] = {}
    out = []
    for i, rec in enumerate(recs):
        key, arrays = rg.gather(rec)
        if key not in packers:
            lay = rg.layout_of(key)
            packers[key] = lay, rg.Packer(len(packers), lay)
        lay, packer = packers[key]
        sc = codes.setdefault(rec.safety_state, len(codes))
        rc = codes.setdefault(rec.safety_reason, len(codes))
        row = np.empty(packer.length)
        packer.fill(row, (i, rec.t_s, sc, rc), arrays, rec)
        out.append((lay, row))
    return out, {c: s for s, c in codes.items()}


def _log(path: Path, spec: sk.LogSpec, recs: list[CycleRecord], block: int) -> bytes:
    """The file of recs written one by one (block 0) or from rows, at most block at once."""
    sink = sk.LogSink(dataclasses.replace(spec, path=path))
    rows, strings = _rows(recs)
    i = 0
    while i < len(rows):
        if not block:
            sink.write(rg.rebuild(rows[i][1], rows[i][0], strings))
            i += 1
            continue
        j = i + 1
        while j < len(rows) and j - i < block and rows[j][0] == rows[i][0]:
            j += 1
        assert sink.write_rows(rows[i][0], np.stack([r for _, r in rows[i:j]]), strings)
        i = j
    sink.finish()
    return path.read_bytes()


@pytest.mark.parametrize(
    ("seed", "open_ns", "chunk_bytes"),
    [
        (0, 1_797_728_544_000_000_100, sk.CHUNK_SIZE),  # nsec varints of 1, 3, 4, 5 bytes
        (1, 1_797_728_544_999_500_000, 20_000),  # a second's wrap; small chunks
    ],
)
@pytest.mark.parametrize("block", [1, 7, 512])
def test_rows_give_the_file_of_single_records(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    seed: int,
    open_ns: int,
    chunk_bytes: int,
    block: int,
) -> None:
    """Byte-identical files (chunks split where write() splits them by size and by time,
    message indexes, statistics, summary), for blocks of every size."""
    monkeypatch.setattr(sk.time, "time_ns", lambda: open_ns)  # the attachment's time
    monkeypatch.setattr(sk, "CHUNK_SIZE", chunk_bytes)
    spec = sk.LogSpec.build(tmp_path / "x.mcap", to_yaml(Config()), {}, t0_s=0.0)
    recs = _records(seed)
    want = _log(tmp_path / "single.mcap", spec, recs, 0)
    got = _log(tmp_path / "rows.mcap", spec, recs, block)
    assert got == want
    summary = make_reader(io.BytesIO(got)).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 3


def test_a_log_from_rows_reads_back_with_crcs(tmp_path: Path) -> None:
    """The mcap reader (CRC checks on) decodes every message of every channel with the
    file's own schemas, one per cycle and topic, in log-time order."""
    spec = sk.LogSpec.build(tmp_path / "x.mcap", to_yaml(Config()), {}, t0_s=0.0)
    recs = _records(2)[:200]
    data = _log(tmp_path / "rows.mcap", spec, recs, 64)
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    classes: dict[int, object] = {}
    per_topic: dict[str, int] = {}
    last = 0
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        assert schema is not None
        cls = classes.setdefault(schema.id, proto.message_class(schema.name, schema.data))
        decoded = cls.FromString(message.data)  # type: ignore[attr-defined]
        assert decoded.ListFields()
        assert message.log_time >= last
        last = message.log_time
        per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
    assert per_topic["/controller/state"] == per_topic["/tf"] == len(recs)
    n_truth = sum(r.truth is not None for r in recs)
    assert per_topic["/truth/robot"] == n_truth


def test_rows_that_need_the_single_path_are_refused(tmp_path: Path) -> None:
    """A time that is not finite, or decimation: write_rows declines, writing nothing."""
    spec = sk.LogSpec.build(tmp_path / "x.mcap", to_yaml(Config()), {}, t0_s=0.0)
    rows, strings = _rows(synth.cycles(3))
    lay, row = rows[0]
    bad = row.copy()
    bad[rg.BODY_HEADER] = np.nan
    sink = sk.LogSink(spec)
    assert not sink.write_rows(lay, np.stack([row, bad]), strings)
    assert sink.messages == 0
    sink.finish()
    thin = sk.LogSink(dataclasses.replace(spec, decimate={"/tf": 2}))
    assert not thin.write_rows(lay, row[None], strings)
    thin.finish()


def test_stamps_are_the_reference_timestamps() -> None:
    """Vectorized timestamp fields equal messages.stamp at every varint length."""
    ns = np.asarray(
        [0, 127, 128, 2**14, 2**21 - 1, 2**28, 999_999_999, 10**9, 1_797_728_544_879_444_979],
        dtype=np.int64,
    )
    ls, ln = stamps(ns)
    for k, t in enumerate(ns.tolist()):
        got = stamp_bytes(ns[k : k + 1], int(ls[k]), int(ln[k]))
        assert got.tobytes() == stamp(t)


def test_a_pose_of_the_wrong_length_takes_the_single_path(tmp_path: Path) -> None:
    """A tip position of 4 values: write_rows declines (write() then fails as the
    reference encoder does) instead of writing a wrong /tf."""
    spec = sk.LogSpec.build(tmp_path / "x.mcap", to_yaml(Config()), {}, t0_s=0.0)
    rec = dataclasses.replace(synth.cycles(1)[0], p_tip_W=np.zeros(4))
    rows, strings = _rows([rec])
    sink = sk.LogSink(spec)
    assert not sink.write_rows(rows[0][0], rows[0][1][None], strings)
    with pytest.raises(ValueError):
        sink.write(rec)
    sink.finish()
