"""One sequential pass over an MCAP file that survives a cut end and damaged chunks.

A writer that died (kill -9, full disk) leaves a file without its summary and footer,
possibly ending in half a record; a file copied off a failing disk may have damaged bytes
anywhere. :func:`records` walks the file record by record (it needs no summary): every
chunk is decompressed and its CRC checked before any of its messages is used, so a
damaged chunk is never half-decoded. A record that cannot be read is skipped: by its
length when the next record starts where that length says, else by searching forward for
the next chunk that reads with a valid CRC (resynchronisation). A record that runs past
the end of the file is the cut: reading stops there.

:class:`ScanResult` counts what was read and what was not (bytes, chunks, messages), and
:meth:`ScanResult.describe` says it in one line for ``mgemu export`` / ``report`` /
``recover``.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import breakup_chunk

from app.errors import RecordingError
from app.recording import channels as ch

try:
    from zstandard import ZstdError
except ImportError:  # pragma: no cover

    class ZstdError(Exception):  # type: ignore[no-redef]
        """Placeholder when zstandard is missing."""


MAGIC = b"\x89MCAP0\r\n"
OnMessage = Callable[[Channel, Message], None]
_READ_ERRORS = (
    McapError,
    struct.error,
    ZstdError,
    ValueError,  # also UnicodeDecodeError, mcap's CRCValidationError
    EOFError,
    IndexError,
    RuntimeError,  # lz4 on a damaged frame
)
_RECORD_LIMIT = 1 << 30
"""Largest record accepted [bytes] (a longer length field is damage)."""
_KNOWN = frozenset(int(o) for o in Opcode)
_TOP_LEVEL = {
    Opcode.HEADER: Header,
    Opcode.FOOTER: Footer,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.METADATA: Metadata,
    Opcode.ATTACHMENT: Attachment,
}
"""Top-level records used; the others (indexes, statistics, data end) are skipped."""
_CHUNK_TAG_AT = 37
"""Offset of a chunk's compression string length from its opcode byte."""
_SEARCH_BLOCK = 4 << 20


@dataclass
class ScanResult:
    """What one pass found besides the messages, and how much of the file it could read."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, Attachment] = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)
    """Messages per topic."""
    truncated: bool = False
    """True when the file ended before its footer (the writer did not finish)."""
    problem: str = ""
    """The first read error met, if any."""
    size_bytes: int = 0
    """File size [bytes]."""
    read_bytes: int = 0
    """Bytes of the file in records that were read [bytes]."""
    chunks: int = 0
    """Chunks read (CRC checked)."""
    damaged_chunks: int = 0
    """Records that could not be read and were skipped (chunks, almost always)."""
    skipped_bytes: int = 0
    """Bytes skipped over damage (not counting a cut end) [bytes]."""
    orphan_messages: int = 0
    """Messages on a channel whose record was lost (not readable)."""
    log_time_ns: tuple[int, int] | None = None
    """(first, last) log time of the messages read [ns]."""

    @property
    def damaged(self) -> bool:
        """True when something inside the file (not just its end) could not be read."""
        return bool(self.damaged_chunks or self.skipped_bytes or self.orphan_messages)

    @property
    def complete(self) -> bool:
        """True for a finished, undamaged file."""
        return not self.truncated and not self.damaged

    @property
    def messages(self) -> int:
        return sum(self.message_counts.values())

    def describe(self, cycles: int | None = None) -> str:
        """One line: complete, truncated and/or damaged, with how much was read."""
        if self.complete:
            state = "complete"
        else:
            parts = []
            if self.truncated:
                cut = self.size_bytes - self.read_bytes - self.skipped_bytes
                parts.append(f"truncated (no footer; {max(cut, 0):,} bytes at the end unreadable)")
            if self.damaged:
                what = [f"{self.damaged_chunks} unreadable records"] if self.damaged_chunks else []
                what += [f"{self.skipped_bytes:,} bytes skipped"] if self.skipped_bytes else []
                if self.orphan_messages:
                    what.append(f"{self.orphan_messages} messages without their channel")
                parts.append(f"damaged ({', '.join(what)})")
            state = " and ".join(parts)
        read = f"read {self.read_bytes:,} of {self.size_bytes:,} bytes, {self.messages} messages"
        if cycles is not None:
            read += f", {cycles} cycles"
        return f"{state}: {read}"


def _parse(op: int, content: bytes) -> McapRecord | list[McapRecord] | None:
    """The record(s) of one top-level record body (a chunk: its records, CRC checked)."""
    stream = ReadDataStream(BytesIO(content))
    if op == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        if chunk.uncompressed_size > min(_RECORD_LIMIT, 1024 * len(chunk.data) + 4096):
            raise ValueError(f"implausible uncompressed chunk size {chunk.uncompressed_size}")
        return breakup_chunk(chunk, validate_crc=True)
    if op == Opcode.MESSAGE:
        return Message.read(stream, len(content))
    if op == Opcode.ATTACHMENT:
        crc = int.from_bytes(content[-4:], "little")
        if crc and crc != zlib.crc32(memoryview(content)[:-4]):
            raise ValueError("attachment CRC mismatch")
    kind = _TOP_LEVEL.get(op)  # type: ignore[call-overload]
    return None if kind is None else kind.read(stream)


class _File:
    """Random access to the file being walked."""

    def __init__(self, f: IO[bytes], size: int) -> None:
        self.f, self.size = f, size

    def read(self, pos: int, n: int) -> bytes:
        self.f.seek(pos)
        return self.f.read(n)

    def record_at(self, pos: int) -> tuple[int, int] | None:
        """(opcode, length) of a plausible record starting at ``pos``, else None."""
        head = self.read(pos, 9)
        if len(head) < 9:
            return None
        op, length = head[0], struct.unpack_from("<Q", head, 1)[0]
        if op not in _KNOWN or length > min(_RECORD_LIMIT, self.size - pos - 9):
            return None
        return op, length

    def next_chunk(self, start: int) -> int | None:
        """The first position >= start where a chunk reads with a valid CRC, or None."""
        pos = start
        while pos < self.size:
            block = self.read(pos, _SEARCH_BLOCK + 64)
            off = block.find(b"\x06")
            while 0 <= off < _SEARCH_BLOCK:
                tag = block[off + _CHUNK_TAG_AT : off + _CHUNK_TAG_AT + 8]
                if tag.startswith(_CHUNK_TAGS) and self._chunk_reads(pos + off):
                    return pos + off
                off = block.find(b"\x06", off + 1)
            pos += _SEARCH_BLOCK
        return None

    def _chunk_reads(self, pos: int) -> bool:
        rec = self.record_at(pos)
        if rec is None:
            return False
        try:
            _parse(Opcode.CHUNK, self.read(pos + 9, rec[1]))
        except _READ_ERRORS:
            return False
        return True

    def resume_at(self, pos: int, rec: tuple[int, int] | None) -> int | None:
        """Where to go on after an unreadable record at ``pos``: right after it when a
        plausible record starts there, else at the next chunk that reads; None: nowhere
        (the rest of the file is a cut end)."""
        if rec is not None:
            after = pos + 9 + rec[1]
            if after == self.size or self.record_at(after) is not None:
                return after
        return self.next_chunk(pos + 1)


_CHUNK_TAGS = (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4", b"\x00\x00\x00\x00")
"""How a chunk's compression field starts: zstd, lz4, none."""


def records(path: str | Path, out: ScanResult) -> Iterator[McapRecord]:
    """Every readable record of ``path`` in file order (chunks opened); ``out`` is filled
    with what was found and read. RecordingError if the file is not MCAP at all."""
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise RecordingError(f"cannot open session log {path}: {exc}") from exc
    with f:
        f.seek(0, 2)
        out.size_bytes = size = f.tell()
        src = _File(f, size)
        if src.read(0, len(MAGIC)) != MAGIC:
            raise RecordingError(f"{path} is not an MCAP session log (no MCAP magic)")
        pos = out.read_bytes = len(MAGIC)
        seen_footer = False
        while pos < size and not seen_footer:
            rec = src.record_at(pos)
            got: Any = _DAMAGED
            if rec is not None:
                try:
                    got = _parse(rec[0], src.read(pos + 9, rec[1]))
                except _READ_ERRORS as exc:
                    out.problem = out.problem or f"at byte {pos}: {exc!r}"
            if got is _DAMAGED:
                nxt = src.resume_at(pos, rec)
                if nxt is None:
                    break  # the cut end of the file
                out.damaged_chunks += 1
                out.skipped_bytes += nxt - pos
                out.problem = out.problem or f"unreadable record at byte {pos}"
                pos = nxt
                continue
            assert rec is not None
            out.chunks += rec[0] == Opcode.CHUNK
            out.read_bytes += 9 + rec[1]
            pos += 9 + rec[1]
            for r in got if isinstance(got, list) else ([] if got is None else [got]):
                seen_footer = seen_footer or isinstance(r, Footer)
                yield r
        if seen_footer and src.read(pos, len(MAGIC)) == MAGIC:
            out.read_bytes += len(MAGIC)
        out.truncated = not seen_footer


_DAMAGED = object()


def account(
    rec: object,
    out: ScanResult,
    topics: Collection[str] | None = (),
    on: OnMessage | None = None,
) -> None:
    """Note one record in ``out`` (channels, schemas, metadata, attachments, message
    counts) and hand a message on ``topics`` (None: all) to ``on``."""
    if isinstance(rec, Message):
        chan = out.channels.get(rec.channel_id)
        if chan is None:
            out.orphan_messages += 1
            return
        out.message_counts[chan.topic] = out.message_counts.get(chan.topic, 0) + 1
        span = out.log_time_ns
        t = rec.log_time
        out.log_time_ns = (t, t) if span is None else (min(span[0], t), max(span[1], t))
        if on is not None and (topics is None or chan.topic in topics):
            on(chan, rec)
    elif isinstance(rec, Channel):
        out.channels[rec.id] = rec
        out.message_counts.setdefault(rec.topic, 0)
    elif isinstance(rec, Schema):
        out.schemas[rec.id] = rec
    elif isinstance(rec, Metadata):
        out.metadata[rec.name] = dict(rec.metadata)
        if rec.name.startswith(ch.CHANNEL_METADATA_PREFIX):
            _channel_from_metadata(rec, out)
    elif isinstance(rec, Attachment):
        out.attachments[rec.name] = rec


def _channel_from_metadata(rec: Metadata, out: ScanResult) -> None:
    """Rebuild the channel (and schema) a ``mgemu.channel.<id>`` record describes, for
    when the chunk holding the channel record is damaged (a real record wins)."""
    try:
        cid = int(rec.name[len(ch.CHANNEL_METADATA_PREFIX) :])
        topic, sid, name = (rec.metadata[k] for k in ("topic", "schema_id", "schema_name"))
        schema = Schema(
            id=int(sid), name=name, encoding=ch.SCHEMA_ENCODING, data=ch.schema_bytes(name)
        )
    except (KeyError, ValueError, OSError):
        return  # not one of ours, or an unknown schema: nothing to rebuild
    out.schemas.setdefault(schema.id, schema)
    if cid not in out.channels:
        out.channels[cid] = Channel(
            id=cid,
            topic=topic,
            message_encoding=ch.MESSAGE_ENCODING,
            schema_id=schema.id,
            metadata={},
        )
        out.message_counts.setdefault(topic, 0)


def scan(
    path: str | Path,
    topics: Collection[str] | None,
    on_message: OnMessage,
    out: ScanResult | None = None,
) -> ScanResult:
    """Read ``path`` front to back, calling ``on_message`` for messages on ``topics``
    (None: all topics); RecordingError if it is not an MCAP file at all. ``out``: the
    ScanResult to fill (``on_message`` may look at its schemas while the scan runs)."""
    out = ScanResult() if out is None else out
    for rec in records(path, out):
        account(rec, out, topics, on_message)
    return out
