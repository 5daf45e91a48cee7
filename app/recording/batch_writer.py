"""mcap's Writer with one call for all the messages of a control cycle.

``Writer.add_message`` costs ~5 µs per message in Python (a Message object, its
serialization through a record builder, the index and statistics updates); a cycle has
8-10 messages. :meth:`BatchWriter.add_batch` writes the same Message records (same bytes,
tests/recording/test_batch_writer.py) into the same chunk, index and statistics with one
struct.pack per message and one buffer write (and their message indexes with one
struct.pack each). It uses the Writer's chunk builder and
statistics, which are private to mcap's Writer (``mcap>=1.6,<2`` in pyproject.toml).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""Message record head: opcode, record length, channel id, sequence, log and publish time."""
_BODY = MESSAGE_HEAD.size - 9
"""Bytes of a Message record after its opcode and length, before its data."""


class _MessageIndex(MessageIndex):
    """A MessageIndex whose entries are written at once (same bytes as
    ``MessageIndex.write``, which makes two calls per entry). ``records`` holds (log time,
    offset) pairs (``add_message``, ``add_batch``) and (n, 2) uint64 arrays of them
    (``add_block``), in the order written."""

    def write(self, stream: RecordBuilder) -> None:
        parts: list[bytes] = []
        pairs: list[int] = []
        n = 0
        for entry in self.records:
            if isinstance(entry, np.ndarray):
                parts.append(struct.pack(f"<{len(pairs)}Q", *pairs))
                parts.append(entry.astype("<u8").tobytes())
                n += len(pairs) // 2 + len(entry)
                pairs = []
            else:
                pairs += entry
        parts.append(struct.pack(f"<{len(pairs)}Q", *pairs))
        n += len(pairs) // 2
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(n * 16)
        stream.write(b"".join(parts))
        stream.finish_record()


class BatchWriter(Writer):
    """A ``mcap.writer.Writer`` (chunked) that also takes a cycle's messages at once."""

    def add_batch(self, messages: list[tuple[int, bytes]], log_time: int, sequence: int) -> None:
        """Write messages (channel id, data) that share log time = publish time [ns] and
        sequence, in order, as ``add_message`` would."""
        cb: Any = self._Writer__chunk_builder  # type: ignore[attr-defined]
        st: Any = self._Writer__statistics  # type: ignore[attr-defined]
        if cb is None or not messages:
            for cid, data in messages:
                self.add_message(cid, log_time, data, log_time, sequence)
            return
        if st.message_count == 0:
            st.message_start_time = log_time
        else:
            st.message_start_time = min(log_time, st.message_start_time)
        st.message_end_time = max(log_time, st.message_end_time)
        if cb.num_messages == 0:
            cb.message_start_time = log_time
        else:
            cb.message_start_time = min(cb.message_start_time, log_time)
        cb.message_end_time = max(cb.message_end_time, log_time)
        buf = cb.record_writer._buffer
        pos = buf.tell()
        counts, indices = st.channel_message_counts, cb.message_indices
        parts: list[bytes] = []
        for cid, data in messages:
            parts.append(
                MESSAGE_HEAD.pack(
                    Opcode.MESSAGE, _BODY + len(data), cid, sequence, log_time, log_time
                )
            )
            parts.append(data)
            index = indices.get(cid)
            if index is None:
                index = indices[cid] = _MessageIndex(channel_id=cid, records=[])
            index.records.append((log_time, pos))
            pos += MESSAGE_HEAD.size + len(data)
            counts[cid] += 1
        buf.write(b"".join(parts))
        st.message_count += len(messages)
        cb.num_messages += len(messages)
        self._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]

    @property
    def open_chunk_bytes(self) -> int:
        """Bytes in the open chunk (0 when none)."""
        cb: Any = self._Writer__chunk_builder  # type: ignore[attr-defined]
        return 0 if cb is None else int(cb.count)

    def add_block(
        self, data: np.ndarray, cids: Sequence[int], starts: np.ndarray, ns: np.ndarray
    ) -> None:
        """Write n cycles' Message records at once: data (n, bytes per cycle) uint8, each
        row the records of channels ``cids`` starting at byte offsets ``starts`` of the row,
        with log times ns (n,) [ns]; the same chunk, index and statistics as add_batch of
        each cycle. The caller splits blocks where add_batch would close a chunk."""
        cb: Any = self._Writer__chunk_builder  # type: ignore[attr-defined]
        st: Any = self._Writer__statistics  # type: ignore[attr-defined]
        n, size = data.shape
        t_min, t_max = int(ns.min()), int(ns.max())
        st.message_start_time = (
            t_min if st.message_count == 0 else min(t_min, st.message_start_time)
        )
        st.message_end_time = max(t_max, st.message_end_time)
        cb.message_start_time = t_min if cb.num_messages == 0 else min(t_min, cb.message_start_time)
        cb.message_end_time = max(t_max, cb.message_end_time)
        buf = cb.record_writer._buffer
        at = buf.tell() + size * np.arange(n, dtype=np.uint64)
        t = ns.astype(np.uint64)
        counts, indices = st.channel_message_counts, cb.message_indices
        for cid, start in zip(cids, starts.tolist(), strict=True):
            index = indices.get(cid)
            if not isinstance(index, _MessageIndex):  # new, or made by add_message
                records = [] if index is None else list(index.records)
                index = indices[cid] = _MessageIndex(channel_id=cid, records=records)
            entries: Any = np.column_stack((t, at + np.uint64(start)))
            index.records.append(entries)
            counts[cid] += n
        buf.write(data.tobytes())
        st.message_count += n * len(cids)
        cb.num_messages += n * len(cids)
        self._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]
