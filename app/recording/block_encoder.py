r"""Many cycles' MCAP Message records at once, from the recorder ring's rows: the fast path
of :meth:`app.recording.sink.LogSink.write` for cycles, byte for byte the same file.

Per cycle the reference path rebuilds a CycleRecord from its ring row, encodes ~10
messages (app.recording.cycle_encoder) and hands them to mcap (BatchWriter.add_batch):
some 100 µs of Python per cycle. Yet for cycles of one row layout, safety strings and
timestamp length, a cycle's Message records (MCAP record head, then the message) are one
fixed byte string but for the numbers in it: the record heads' sequence and log and
publish times, the timestamp copies, the values of the row. So a :class:`CycleTemplate`
lays that string out once, and :meth:`CycleTemplate.fill` writes n cycles as an (n, bytes
per cycle) array with a handful of numpy scatters, whatever n is.

Values are placed as the reference encoder does (float32 fields, doubles rounded to
float32, exact float64 times and ``extra``); /tf's changing poses are computed from the
rows with the same floating-point operations, in the same order, as
:func:`app.recording.messages.tf_poses`. tests/recording/test_block_encoder.py checks that
a log written from rows equals, byte for byte, the one written record by record.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from app.recording import cycle_encoder as ce
from app.recording import messages as msgs
from app.recording import ring as rg
from app.recording.batch_writer import MESSAGE_HEAD
from app.types.telemetry import CycleRecord

_F4, _F8, _U8 = np.dtype("<f4"), np.dtype("<f8"), np.dtype(np.uint8)
_SEQ_AT, _LOG_AT = 11, 15
"""Byte offsets in a Message record of its sequence (u32) and log time (u64; the publish
time follows)."""


def _cols(src: np.ndarray) -> np.ndarray:
    """Row columns of cycle_encoder's value indices (t_s, then the arrays in ring order;
    a ring body is seq, layout id, t_s, two string codes, arrays..., extra values)."""
    return np.where(src == 0, rg.BODY_HEADER, src + rg.BODY_HEADER + 2)


class CycleTemplate(NamedTuple):
    """One cycle's Message records with the positions of everything that changes."""

    buf: np.ndarray
    """The cycle's bytes (uint8): every Message record, in the reference order."""
    topics: tuple[str, ...]
    """Topic of each message."""
    starts: np.ndarray
    """Byte offset of each Message record in buf."""
    idx32: np.ndarray
    col32: np.ndarray
    idx64r: np.ndarray
    col64r: np.ndarray
    idx64: np.ndarray
    col64: np.ndarray
    """Byte positions of the float32, float32-rounded double and exact double numbers,
    and the row columns they come from."""
    bool_pos: np.ndarray
    bool_col: np.ndarray
    """in_contact flags: byte position and the row column of the foot's x force."""
    ts_idx: np.ndarray
    n_ts: int
    """Byte positions of the timestamp copies (ts_len bytes each, one after the other)."""
    seq_idx: np.ndarray
    time_idx: np.ndarray
    """Byte positions of the record heads' sequence (4 bytes) and times (2 x 8 bytes)."""
    pose_idx: np.ndarray
    """Byte positions of /tf's changing poses (messages.tf_poses order)."""
    pose_cols: np.ndarray
    """Row columns of p_tip_W (3), quat_W_tip (4), then each body's p_B_W, quat_W_B."""

    @property
    def size(self) -> int:
        """Bytes per cycle."""
        return len(self.buf)

    def fill(
        self,
        rows: np.ndarray,
        ns: np.ndarray,
        ts: np.ndarray,
        seq: np.ndarray,
        mount: msgs.MountChain,
    ) -> np.ndarray:
        """The Message records of n cycles, (n, size) uint8: rows (n, L) ring bodies, ns
        their log times [ns], ts their encoded timestamps (n, ts_len), seq (n,) the
        records' sequence numbers."""
        n = len(rows)
        out = np.empty((n, len(self.buf)), _U8)
        out[:] = self.buf
        with np.errstate(over="ignore"):  # beyond float32's range: +-inf, as the reference
            out[:, self.idx32] = rows[:, self.col32].astype(_F4, order="C").view(_U8)
            out[:, self.idx64r] = rows[:, self.col64r].astype(_F4, order="C").astype(_F8).view(_U8)
            out[:, self.pose_idx] = _tf_poses(rows[:, self.pose_cols], mount).view(_U8)
        out[:, self.idx64] = np.ascontiguousarray(rows[:, self.col64]).view(_U8)
        if len(self.bool_pos):
            f = rows[:, self.bool_col[:, None] + np.arange(3)]
            out[:, self.bool_pos] = (f != 0.0).any(axis=2)
        out[:, self.ts_idx] = np.tile(ts, self.n_ts)
        k = len(self.starts)
        out[:, self.seq_idx] = np.tile(seq.astype("<u4").view(_U8).reshape(n, 4), k)
        out[:, self.time_idx] = np.tile(ns.astype("<u8").view(_U8).reshape(n, 8), 2 * k)
        return out


def _tf_poses(v: np.ndarray, mount: msgs.MountChain) -> np.ndarray:
    """messages.tf_poses of n cycles at once, (n, 7 (1 + bodies)) float32-rounded doubles,
    from v = (p_tip_W, quat_W_tip, each body's p_B_W, quat_W_B) per row; the same float
    operations in the same order (so the same bits)."""
    px, py, pz, qw, qx, qy, qz = v[:, :7].T
    inv = 1.0 / np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw * inv, qx * inv, qy * inv, qz * inv
    l_BF = mount.sensor_height_m + mount.mount_length_m
    out = np.empty((len(v), v.shape[1]))
    out[:, 0] = px + 2 * (x * z + w * y) * l_BF
    out[:, 1] = py + 2 * (y * z - w * x) * l_BF
    out[:, 2] = pz + (1 - 2 * (x * x + y * y)) * l_BF - mount.base_height_m
    out[:, 3], out[:, 4], out[:, 5], out[:, 6] = -qx, qw, qz, -qy
    out[:, 7:] = v[:, 7:]
    return out.astype(_F4).astype(_F8)


def _bytes_of(start: int, idx: np.ndarray) -> np.ndarray:
    return start + np.asarray(idx, dtype=np.intp)


def build(
    rec: CycleRecord,
    lay: rg.RowLayout,
    ts_len: int,
    mount: msgs.MountChain,
    channel: Callable[[str], int],
) -> CycleTemplate | None:
    """The template of cycles like ``rec`` (its layout ``lay`` and strings) whose timestamp
    takes ts_len bytes; channel(topic) gives a topic's channel id (called in message
    order). None when the reference encoder does not take the layout either
    (cycle_encoder's templates refuse it)."""
    body = ce._build(rec)
    poses = [(rec.p_tip_W, rec.quat_W_tip)]
    poses += [(b.p_B_W, b.quat_W_B) for b in (rec.truth, rec.reference) if b is not None]
    if body is None or any(np.size(p) != 3 or np.size(q) != 4 for p, q in poses):
        return None  # the one-by-one path gives the reference encoder's error
    where = np.full(len(body.buf), -1, dtype=np.intp)
    """Position in the cycle of each byte of the body template."""
    parts: list[bytes] = []
    topics: list[str] = []
    starts: list[int] = []
    ts_pos: list[np.ndarray] = []
    pose_idx = np.zeros(0, np.intp)
    extra_idx: list[int] = []
    pos = 0

    def record(topic: str, data_len: int) -> int:
        """Append a Message record head; the position of its data."""
        nonlocal pos
        parts.append(
            MESSAGE_HEAD.pack(5, MESSAGE_HEAD.size - 9 + data_len, channel(topic), 0, 0, 0)
        )
        topics.append(topic)
        starts.append(pos)
        pos += MESSAGE_HEAD.size
        return pos

    order = [s for s in body.spans]
    arm_at = next(i for i, s in enumerate(order) if s[0] == "/arm/joint_states")
    order.insert(arm_at + 1, ("/tf", 0, 0))
    for topic, a, b in order:
        if topic == "/tf":
            tf = ce._tf_template(ts_len, msgs.tf_bodies(rec), mount)
            at = record(topic, len(tf.buf))
            parts.append(tf.buf.tobytes())
            ts_pos.append(_bytes_of(at, tf.ts_idx))
            pose_idx = _bytes_of(at, tf.pose_idx)
            pos += len(tf.buf)
            continue
        suffix = b""
        if topic == "/controller/state":
            suffix = msgs.controller_suffix(rec)
        at = record(topic, ts_len + (b - a) + len(suffix))
        parts.append(bytes(ts_len) + body.buf[a:b].tobytes() + suffix)
        ts_pos.append(np.arange(at, at + ts_len))
        where[a:b] = np.arange(at + ts_len, at + ts_len + (b - a))
        pos = at + ts_len + (b - a)
        if suffix:
            extra_idx = [pos + o for o in _extra_offsets(rec, len(suffix))]
            pos += len(suffix)
    buf = np.frombuffer(bytearray(b"".join(parts)), dtype=_U8)
    assert len(buf) == pos
    n_extra = len(lay.extra_keys)
    extra_cols = np.arange(lay.length - n_extra, lay.length)
    col64 = np.concatenate([_cols(body.src64), extra_cols]).astype(np.intp)
    idx64 = np.concatenate(
        [where[body.idx64], (np.asarray(extra_idx, np.intp)[:, None] + np.arange(8)).ravel()]
    )
    s = np.asarray(starts, np.intp)
    return CycleTemplate(
        buf=buf,
        topics=tuple(topics),
        starts=s,
        idx32=where[body.idx32],
        col32=_cols(body.src32),
        idx64r=where[body.idx64r],
        col64r=_cols(body.src64r),
        idx64=idx64,
        col64=col64,
        bool_pos=where[body.bool_pos],
        bool_col=_cols(body.bool_src),
        ts_idx=np.concatenate(ts_pos),
        n_ts=sum(len(p) for p in ts_pos) // ts_len,
        seq_idx=(s[:, None] + _SEQ_AT + np.arange(4)).ravel(),
        time_idx=(s[:, None] + _LOG_AT + np.arange(16)).ravel(),
        pose_idx=pose_idx,
        pose_cols=_pose_cols(lay),
    )


def _extra_offsets(rec: CycleRecord, suffix_len: int) -> list[int]:
    """Offsets in /controller/state's suffix of each ``extra`` double: its entries are
    the suffix's last fields, each ending with the 8 bytes of its value."""
    entries = [len(msgs._extra({k: v})) for k, v in rec.extra.items()]
    at, out = suffix_len - sum(entries), []
    for n in entries:
        at += n
        out.append(at - 8)
    return out


def _pose_cols(lay: rg.RowLayout) -> np.ndarray:
    """Row columns of the values tf_poses takes (p_tip_W, quat_W_tip, bodies' poses)."""
    sl = lay.slices
    nc = len(rg.CYCLE_ARRAYS)
    p_tip, q_tip = rg.CYCLE_ARRAYS.index("p_tip_W"), rg.CYCLE_ARRAYS.index("quat_W_tip")
    cols = [np.arange(*sl[p_tip][:2]), np.arange(*sl[q_tip][:2])]
    first = nc + int(lay.has_q_true)
    for k in range(int(lay.has_truth) + int(lay.has_reference)):
        b = first + k * len(rg.BODY_ARRAYS)
        cols += [np.arange(*sl[b][:2]), np.arange(*sl[b + 1][:2])]
    return np.concatenate(cols).astype(np.intp)


_VARINT_LIMITS = np.asarray([1 << (7 * k) for k in range(1, 10)], dtype=np.uint64)


def varint_lengths(x: np.ndarray) -> np.ndarray:
    """Bytes of the varint of each x >= 0."""
    return 1 + np.searchsorted(_VARINT_LIMITS, x.astype(np.uint64), side="right")


def varints(x: np.ndarray, k: int) -> np.ndarray:
    """(n, k) bytes of the k-byte varints of x (each x needs exactly k bytes)."""
    shifts = 7 * np.arange(k, dtype=np.int64)
    out = (x[:, None] >> shifts) & 0x7F
    out[:, :-1] |= 0x80
    return out.astype(_U8)


def stamps(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sec varint length, nsec varint length) of each log time [ns] (messages.stamp)."""
    sec, nsec = np.divmod(ns, 1_000_000_000)
    return varint_lengths(sec), varint_lengths(nsec)


def stamp_bytes(ns: np.ndarray, ls: int, ln: int) -> np.ndarray:
    """(n, 4 + ls + ln) bytes of messages.stamp(ns) for times whose sec and nsec varints
    take ls and ln bytes."""
    sec, nsec = np.divmod(ns, 1_000_000_000)
    n = len(ns)
    head = np.tile(np.frombuffer(bytes((0x0A, 2 + ls + ln, 0x08)), _U8), (n, 1))
    tag = np.full((n, 1), 0x10, _U8)
    return np.hstack([head, varints(sec, ls), tag, varints(nsec, ln)])
