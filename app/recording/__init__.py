"""Session log: MCAP with protobuf messages (Foxglove well-known schemas where one fits).

- :class:`ProcessRecorder` (process_writer.py): the one recorder (engine, runs, tests,
  benchmarks); the loop copies each cycle into a shared-memory ring (ring.py), a child
  process (process_child.py) encodes and writes MCAP through sink.py: runs of cycle rows
  of one layout at once (block_encoder.py, byte-identical to one record at a time).
- :class:`SessionLog` / :func:`read_log` (reader.py): config, events, parameters, per-topic
  arrays and :meth:`SessionLog.cycles` (the CycleRecord fields as arrays).
- :func:`export_csv` (export.py): one CSV per topic, column names with units.
- Topics: channels.py; schemas and the log's precision: proto.py; message layout:
  messages.py (wire.py writes the protobuf bytes; cycle_encoder.py writes a cycle's
  messages from per-layout templates, byte-identical); decoding of every log version:
  decode.py.
- :class:`LiveSpec` (live.py): also stream the log's messages to the Foxglove app
  (foxglove-sdk WebSocket server in the recorder process).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.recording.cycles import BodySeries, CycleSeries
    from app.recording.export import export_csv
    from app.recording.live import LiveSpec
    from app.recording.process_writer import ProcessRecorder
    from app.recording.reader import SessionLog, read_log

_MODULE_OF = {
    "BodySeries": "cycles",
    "CycleSeries": "cycles",
    "LiveSpec": "live",
    "ProcessRecorder": "process_writer",
    "SessionLog": "reader",
    "export_csv": "export",
    "read_log": "reader",
}
"""Where each name lives: imported on first use, so the recorder child, which imports
this package for its writing modules, starts without the reader's and the config's
imports (pydantic: ~0.25 s of its start-up, during which a free-running run waits)."""


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'app.recording' has no attribute {name!r}")
    return getattr(importlib.import_module(f"app.recording.{module}"), name)


__all__ = [
    "BodySeries",
    "CycleSeries",
    "LiveSpec",
    "ProcessRecorder",
    "SessionLog",
    "export_csv",
    "read_log",
]
