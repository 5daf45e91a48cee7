r"""A shared-memory ring of float64 rows (one producer, one consumer) and the row layout of a
CycleRecord in it.

Ring: a ``multiprocessing.shared_memory`` block of an int64 header (16 slots) and C float64
slots. ``head`` (slots ever written, producer-owned) and ``tail`` (slots ever consumed,
consumer-owned) only grow; the used part is ``head - tail <= C``. An entry is ``[stamp, L,
body..., crc]``: ``stamp`` is the entry's absolute position (the value ``tail`` has when
the entry is next), ``L`` its length in slots, ``crc`` the CRC-32 of every slot before it.
An entry that does not fit before the end of the buffer is preceded by a one-slot SKIP
marker ``-(position + 1)`` and placed at slot 0.

Memory ordering (chosen: validate, do not trust the order of stores). The producer fills
an entry, then advances ``head``; the consumer reads ``head``, copies the entry and only
accepts the copy if its stamp is the expected position, its length fits and its CRC
matches; otherwise the entry is "not visible yet" and read again later. So a consumer on
a weakly ordered CPU (AArch64, POWER), which may see the new ``head`` before the entry's
payload, never decodes a torn or stale entry: stale slots carry an older stamp (positions
never repeat) and a torn copy fails its CRC. The consumer advances ``tail`` only after the
check, a store that depends on the loads it checked, and the producer writes into freed
slots only after reading that ``tail``, so neither side overwrites what the other still
reads. On x86-64 (TSO) every check passes the first time. What this needs from the
machine: aligned 64-bit loads and stores that are single-copy atomic (the head and tail
indices), i.e. a 64-bit platform; :meth:`Ring.create` refuses others with that reason.

Row (the body): ``[seq, layout_id, t_s, safety_state code, safety_reason code, cycle
arrays..., q_arm_true?, truth arrays?, reference arrays?, extra values...]``. A
:class:`RowLayout` (array shapes, which optional parts are present, the extra keys) is
sent to the consumer once; strings are sent once as codes.
"""

from __future__ import annotations

import math
import sys
import zlib
from dataclasses import dataclass
from functools import cached_property
from multiprocessing import shared_memory
from operator import attrgetter
from typing import Any

import numpy as np

from app.errors import RecordingError
from app.types.telemetry import BodyTruth, CycleRecord

HEAD, TAIL, WRITTEN, DROPPED, FAILED, DONE, MESSAGES, READY, LAST_T, LIVE_PORT = range(10)
"""Header slots: producer index, consumer index, the consumer's counters and flags,
(LAST_T, float64 bits) the sample time of the last cycle the consumer wrote [s], and the
port of the consumer's Foxglove WebSocket server (0: none yet)."""
_HEADER_SLOTS = 16
_HEADER_BYTES = 8 * _HEADER_SLOTS
FRAME = 3
"""Slots an entry adds around its body: stamp, L, crc."""
BODY_HEADER = 2
"""Body slots before the row: seq, layout_id."""

CYCLE_ARRAYS = (
    "wrench_raw_S",
    "wrench_comp_B_W",
    "q_arm_rad",
    "qd_arm_rad_s",
    "qd_cmd_rad_s",
    "p_tip_W",
    "quat_W_tip",
    "dx",
    "v",
    "twist_cmd_W",
)
BODY_ARRAYS = ("p_B_W", "quat_W_B", "twist_B_W", "q_limbs_rad", "foot_force_W", "com_W", "vcom_W")
_cycle_arrays = attrgetter(*CYCLE_ARRAYS)
_body_arrays = attrgetter(*BODY_ARRAYS)
_FF = BODY_ARRAYS.index("foot_force_W")


class Ring:
    """The shared block: header counters and the float64 slot buffer."""

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self.shm = shm
        self.owner = owner
        self.hdr = np.ndarray((_HEADER_SLOTS,), dtype=np.int64, buffer=shm.buf)
        self.hdr_f = self.hdr.view(np.float64)
        """The header as float64 (slot LAST_T)."""
        n = (shm.size - _HEADER_BYTES) // 8
        self.buf = np.ndarray((n,), dtype=np.float64, buffer=shm.buf, offset=_HEADER_BYTES)
        self.capacity = n
        """Slots [float64]."""
        self._pending = (0, 0)
        """Producer: (absolute position, L) of the entry last reserved."""
        self._peeked = 0
        """Consumer: L of the entry last returned by peek()."""

    @classmethod
    def create(cls, n_bytes: int) -> Ring:
        """A new zeroed ring of about ``n_bytes`` (at least 64 slots); every page is touched
        here, so the loop never takes a page fault on it. RecordingError on a platform
        without atomic 64-bit stores (32-bit)."""
        if sys.maxsize < 2**62:
            raise RecordingError(
                "the recorder's shared ring needs a 64-bit platform (single-copy atomic "
                "aligned 64-bit loads and stores for its indices); this Python is 32-bit"
            )
        size = _HEADER_BYTES + 8 * max(64, int(n_bytes) // 8)
        ring = cls(shared_memory.SharedMemory(create=True, size=size), owner=True)
        ring.hdr[:] = 0
        ring.hdr_f[LAST_T] = math.nan
        ring.buf[:] = 0.0
        return ring

    @classmethod
    def attach(cls, name: str) -> Ring:
        """The ring another process created."""
        return cls(shared_memory.SharedMemory(name=name), owner=False)

    @property
    def name(self) -> str:
        return self.shm.name

    # ------------------------------------------------------------------ producer

    def reserve(self, n_body: int) -> np.ndarray | None:
        """Producer: a view of ``n_body`` free contiguous body slots, or None if the ring
        has no room. Writes a SKIP marker (and skips the buffer's end) when needed; call
        :meth:`publish` after filling the view."""
        cap, n = self.capacity, n_body + FRAME
        head = int(self.hdr[HEAD])
        pos = head % cap
        room = cap - pos
        skip = room if room < n else 0
        if n > cap or head + skip + n - int(self.hdr[TAIL]) > cap:
            return None
        if skip:
            self.buf[pos] = -(head + 1)
            self.hdr[HEAD] = head = head + skip
            pos = 0
        self._pending = (head, n)
        return self.buf[pos + 2 : pos + n - 1]

    def publish(self) -> None:
        """Producer: frame the entry last reserved (stamp, L, CRC), then advance head."""
        head, n = self._pending
        pos = head % self.capacity
        entry = self.buf[pos : pos + n]
        entry[0], entry[1] = head, n
        entry[n - 1] = zlib.crc32(entry[: n - 1].data)
        self.hdr[HEAD] = head + n

    # ------------------------------------------------------------------ consumer

    def peek(self) -> np.ndarray | None:
        """Consumer: a checked copy of the oldest unread entry's body, or None when the
        ring is empty or that entry is not (wholly) visible yet."""
        cap, buf = self.capacity, self.buf
        while True:
            tail, head = int(self.hdr[TAIL]), int(self.hdr[HEAD])
            if tail >= head:
                return None
            pos = tail % cap
            stamp = buf[pos]
            if stamp == -(tail + 1):  # SKIP: continue at slot 0
                self.hdr[TAIL] = tail + cap - pos
                continue
            if stamp != tail:
                return None
            n = buf[pos + 1]
            if not FRAME <= n <= min(cap - pos, head - tail):
                return None
            entry = buf[pos : pos + int(n)].copy()
            if entry[0] != tail or entry[-1] != zlib.crc32(entry[:-1].data):
                return None
            self._peeked = len(entry)
            return entry[2:-1]

    def release(self) -> None:
        """Consumer: free the entry peek() returned last."""
        self.hdr[TAIL] += self._peeked
        self._peeked = 0

    def close(self) -> None:
        """Detach (and unlink, for the creator)."""
        del self.hdr, self.hdr_f, self.buf
        try:
            self.shm.close()
        except BufferError:  # a view is still alive somewhere; the mapping goes at exit
            pass
        finally:
            if self.owner:
                self.shm.unlink()


@dataclass(frozen=True)
class RowLayout:
    """Where each CycleRecord field sits in a row (sent to the consumer once)."""

    shapes: tuple[tuple[int, ...], ...]
    """Shapes of the arrays in row order (cycle, q_arm_true?, truth?, reference?)."""
    has_q_true: bool
    has_truth: bool
    has_reference: bool
    extra_keys: tuple[str, ...]

    @cached_property
    def length(self) -> int:
        """Slots of a body (seq, layout id, row)."""
        n = sum(math.prod(s) for s in self.shapes)
        return BODY_HEADER + 3 + n + len(self.extra_keys)

    @cached_property
    def slices(self) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
        """(start, stop, shape) of each array in a body."""
        out, i = [], BODY_HEADER + 3
        for shape in self.shapes:
            n = math.prod(shape)
            out.append((i, i + n, shape))
            i += n
        return tuple(out)

    @cached_property
    def views(self) -> tuple[tuple[int, int, tuple[int, ...] | None], ...]:
        """:attr:`slices` with shape None for 1-D arrays (a slice is already the view)."""
        return tuple((a, b, None if len(s) == 1 else s) for a, b, s in self.slices)


def gather(rec: CycleRecord) -> tuple[tuple[Any, ...], list[np.ndarray]]:
    """(layout key, arrays in row order) of ``rec``: attribute reads only, no copies."""
    arrays = list(_cycle_arrays(rec))
    q_true, truth, ref = rec.q_arm_true_rad, rec.truth, rec.reference
    if q_true is not None:
        arrays.append(q_true)
    if truth is not None:
        arrays += _body_arrays(truth)
    if ref is not None:
        arrays += _body_arrays(ref)
    flags = (q_true is not None, truth is not None, ref is not None)
    return (tuple([a.shape for a in arrays]), flags, tuple(rec.extra)), arrays


def layout_of(key: tuple[Any, ...]) -> RowLayout:
    """The RowLayout of a :func:`gather` key."""
    shapes, (has_q_true, has_truth, has_reference), extra = key
    return RowLayout(shapes, has_q_true, has_truth, has_reference, extra)


class Packer:
    """Producer side of one layout: fills a body from a record's gathered arrays."""

    def __init__(self, lid: int, lay: RowLayout) -> None:
        self.lid = lid
        self.length = lay.length
        self.flatten = tuple(i for i, s in enumerate(lay.shapes) if len(s) != 1)
        """Arrays that are not 1-D (foot forces): flattened before concatenation."""
        self.extra_at = self.length - len(lay.extra_keys)

    def fill(self, out: np.ndarray, head: tuple[float, ...], arrays: list[Any], rec: Any) -> None:
        """Write the body into ``out`` (length slots); head: seq, t_s, state, reason codes.

        Raises TypeError/ValueError for values that are not real numbers.
        """
        for i in self.flatten:
            arrays[i] = arrays[i].reshape(-1)
        out[:5] = (head[0], self.lid, head[1], head[2], head[3])
        np.concatenate(arrays, out=out[5 : self.extra_at])
        if self.extra_at < self.length:
            out[self.extra_at :] = tuple(rec.extra.values())


def rebuild(row: np.ndarray, lay: RowLayout, strings: dict[int, Any]) -> CycleRecord:
    """The CycleRecord of one body (``row`` owned by the caller, arrays are views of it)."""
    arrays = [row[a:b] if shape is None else row[a:b].reshape(shape) for a, b, shape in lay.views]
    nc = len(CYCLE_ARRAYS)
    fields = dict(zip(CYCLE_ARRAYS, arrays[:nc], strict=True))
    rest = arrays[nc:]
    q_true = rest.pop(0) if lay.has_q_true else None
    bodies: list[BodyTruth | None] = []
    for present in (lay.has_truth, lay.has_reference):
        if present:
            nb = len(BODY_ARRAYS)
            bodies.append(BodyTruth(**dict(zip(BODY_ARRAYS, rest[:nb], strict=True))))
            rest = rest[nb:]
        else:
            bodies.append(None)
    n_extra = len(lay.extra_keys)
    extra_vals = row[len(row) - n_extra :].tolist() if n_extra else []
    return CycleRecord(
        t_s=float(row[BODY_HEADER]),
        safety_state=strings[int(row[BODY_HEADER + 1])],
        safety_reason=strings[int(row[BODY_HEADER + 2])],
        truth=bodies[0],
        reference=bodies[1],
        q_arm_true_rad=q_true,
        extra=dict(zip(lay.extra_keys, extra_vals, strict=True)),
        **fields,
    )
