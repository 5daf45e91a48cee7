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
from typing import Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

_MESSAGE = struct.Struct("<BQHIQQ")
"""Message record head: opcode, record length, channel id, sequence, log and publish time."""
_BODY = _MESSAGE.size - 9
"""Bytes of a Message record after its opcode and length, before its data."""


class _MessageIndex(MessageIndex):
    """A MessageIndex whose entries are written with one struct.pack (same bytes as
    ``MessageIndex.write``, which makes two calls per entry)."""

    def write(self, stream: RecordBuilder) -> None:
        n = len(self.records)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(n * 16)
        stream.write(struct.pack(f"<{2 * n}Q", *(x for entry in self.records for x in entry)))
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
                _MESSAGE.pack(Opcode.MESSAGE, _BODY + len(data), cid, sequence, log_time, log_time)
            )
            parts.append(data)
            index = indices.get(cid)
            if index is None:
                index = indices[cid] = _MessageIndex(channel_id=cid, records=[])
            index.records.append((log_time, pos))
            pos += _MESSAGE.size + len(data)
            counts[cid] += 1
        buf.write(b"".join(parts))
        st.message_count += len(messages)
        cb.num_messages += len(messages)
        self._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]
