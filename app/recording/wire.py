r"""Protocol Buffers wire format, written by hand for the log's fixed message layouts.

Only what the session log needs: varints, tags, length-delimited fields, doubles and floats
(packed when repeated) and strings. Every scalar is written explicitly, zeros included (valid
protobuf; a decoder reads the same values back), so a layout's byte length depends only
on its array lengths, strings and the timestamp. Field numbers come from the message
descriptors (app.recording.proto), never typed twice.

    tag(field, wire type) = varint(field << 3 | wire type)
    wire types: 0 varint, 1 64-bit (double), 2 length-delimited, 5 32-bit (fixed32)
"""

from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np

VARINT, I64, LEN, I32 = 0, 1, 2, 5
_DOUBLE = struct.Struct("<d").pack
_FIXED32 = struct.Struct("<I").pack
_F64 = np.dtype("<f8")
_F32 = np.dtype("<f4")


def varint(n: int) -> bytes:
    """Unsigned LEB128 varint of ``n`` >= 0 (negative int32/int64 are not needed here)."""
    if n < 0x80:
        return bytes((n,))
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


@lru_cache(maxsize=1024)
def tag(field: int, wire_type: int) -> bytes:
    """The key of a field."""
    return varint(field << 3 | wire_type)


def length_delimited(field: int, payload: bytes) -> bytes:
    """A LEN field: tag, byte length, payload (a string, bytes or an embedded message)."""
    return tag(field, LEN) + varint(len(payload)) + payload


@lru_cache(maxsize=4096)
def string(field: int, s: str) -> bytes:
    """A string field (UTF-8); cached: the log's strings repeat (names, states)."""
    return length_delimited(field, s.encode("utf-8"))


@lru_cache(maxsize=1024)
def _len_prefix(field: int, n_bytes: int) -> bytes:
    return tag(field, LEN) + varint(n_bytes)


def double(field: int, x: float) -> bytes:
    """A double field (written even when zero)."""
    return tag(field, I64) + _DOUBLE(x)


def fixed32(field: int, n: int) -> bytes:
    """A fixed32 field."""
    return tag(field, I32) + _FIXED32(n)


def enum(field: int, n: int) -> bytes:
    """An enum (or non-negative integer) field."""
    return tag(field, VARINT) + varint(n)


def packed_doubles(field: int, a: np.ndarray) -> bytes:
    """A packed ``repeated double`` field of the flattened array (b'' when empty)."""
    data = (a if type(a) is np.ndarray and a.dtype == _F64 else np.asarray(a, _F64)).tobytes()
    if not data:
        return b""
    return _len_prefix(field, len(data)) + data


def packed_floats(field: int, a: np.ndarray) -> bytes:
    """A packed ``repeated float`` field of the flattened array, rounded to float32
    (b'' when empty)."""
    with np.errstate(over="ignore"):  # beyond float32's range (3.4e38): +-inf
        data = np.asarray(a, _F32).tobytes()
    if not data:
        return b""
    return _len_prefix(field, len(data)) + data


def as_float32(a: object) -> np.ndarray:
    """Float64 values rounded to the nearest float32 (relative error <= 2**-24 = 6e-8): a
    double field of such values has zero low 29 mantissa bits, which compress."""
    with np.errstate(over="ignore"):
        return np.asarray(a, _F32).astype(_F64)


def packed_bools(field: int, flags: list[bool]) -> bytes:
    """A packed ``repeated bool`` field (b'' when empty)."""
    if not flags:
        return b""
    return tag(field, LEN) + varint(len(flags)) + bytes(flags)


def timestamp(ns: int) -> bytes:
    """A google.protobuf.Timestamp message of a UTC time [ns since the epoch]."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return b"\x08" + varint(sec) + b"\x10" + varint(nsec)
