"""BatchWriter.add_batch writes the very bytes of add_message, message for message."""

from __future__ import annotations

import io

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from app.recording.batch_writer import BatchWriter

CHUNK = 4096
"""Small chunks, so batches straddle chunk ends."""


def _write(cycles: list[list[tuple[int, bytes]]], batched: bool) -> bytes:
    out = io.BytesIO()
    w = BatchWriter(out, chunk_size=CHUNK, compression=CompressionType.NONE)
    w.start(profile="", library="test")
    for k in range(3):
        sid = w.register_schema(f"s{k}", "protobuf", b"schema")
        w.register_channel(f"/t{k}", "protobuf", sid)
    for i, batch in enumerate(cycles):
        ns = 1_800_000_000_000_000_000 + i * 1_000_000
        if batched:
            w.add_batch(batch, ns, i)
        else:
            for cid, data in batch:
                Writer.add_message(w, cid, ns, data, ns, i)
        if i % 7 == 6:
            w.flush()
    w.finish()
    return out.getvalue()


messages = st.lists(
    st.lists(st.tuples(st.integers(1, 3), st.binary(max_size=300)), max_size=6),
    min_size=1,
    max_size=40,
)


@settings(max_examples=40, deadline=None)
@given(messages)
def test_batches_equal_single_messages(cycles: list[list[tuple[int, bytes]]]) -> None:
    """Same file bytes (records, indexes, statistics, summary) either way."""
    assert _write(cycles, batched=True) == _write(cycles, batched=False)


def test_batched_file_reads_back_with_crcs() -> None:
    """The mcap reader (CRC checks on) gives every message back, in order."""
    rng = np.random.default_rng(0)
    cycles = [
        [
            (int(c), rng.bytes(int(n)))
            for c, n in zip([1, 2, 3], rng.integers(0, 900, 3), strict=True)
        ]
        for _ in range(200)
    ]
    data = _write(cycles, batched=True)
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    got = [(c.id, bytes(m.data), m.sequence) for _, c, m in reader.iter_messages()]
    want = [(cid, d, i) for i, batch in enumerate(cycles) for cid, d in batch]
    assert got == want
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(want)
