"""Message bytes -> the JSON-shaped dicts the reader flattens, for every log version.

- ``json`` channels (logs before protobuf): the JSON text as written;
- ``protobuf`` channels: decoded with the schema record of the file alone (a descriptor pool
  built from its FileDescriptorSet, see app.recording.proto.message_class), then shaped
  like the JSON messages of earlier versions, so series, cycles and CSV columns are the
  same: ``mgemu.Contacts`` foot forces (k * 3,) -> k rows of (x, y, z); ``data_json`` /
  ``params_json`` -> ``data`` / ``params``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.errors import RecordingError
from app.recording import channels as ch
from app.recording import proto
from app.recording.codec import decode as decode_json

Decoder = Callable[[bytes], dict[str, Any]]


def _contacts(msg: dict[str, Any]) -> dict[str, Any]:
    for which in ("testbed", "reference"):
        c = msg.get(which)
        if c is not None:
            c["foot_force_W"] = np.reshape(c["foot_force_W"], (-1, 3)).tolist()
    return msg


def _json_field(src: str, dst: str) -> Callable[[dict[str, Any]], dict[str, Any]]:
    def shape(msg: dict[str, Any]) -> dict[str, Any]:
        text = msg.pop(src, "")
        msg[dst] = decode_json(text.encode("utf-8")) if text else {}
        return msg

    return shape


_SHAPES: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
    "mgemu.Contacts": _contacts,
    "mgemu.Event": _json_field("data_json", "data"),
    "mgemu.Parameters": _json_field("params_json", "params"),
}


def protobuf_decoder(schema_name: str, schema_data: bytes) -> Decoder:
    """Decoder of a protobuf channel from its schema record (name, FileDescriptorSet)."""
    cls = proto.message_class(schema_name, schema_data)
    shape = _SHAPES.get(schema_name)

    def dec(data: bytes) -> dict[str, Any]:
        msg = proto.to_dict(cls.FromString(data))
        return shape(msg) if shape is not None else msg

    return dec


def decoder(message_encoding: str, schema: Any | None) -> Decoder:
    """Decoder of a channel with ``message_encoding`` and its schema record (or None)."""
    if message_encoding == ch.JSON_ENCODING:
        return decode_json
    if message_encoding == proto.ENCODING and schema is not None:
        return protobuf_decoder(schema.name, bytes(schema.data))
    raise RecordingError(
        f"cannot decode message encoding {message_encoding!r}"
        + ("" if schema is not None else " without its schema record")
    )
