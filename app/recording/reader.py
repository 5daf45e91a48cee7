"""Read a session log back: config, metadata, events, parameters and per-topic arrays.

    log = SessionLog.open("session.mcap")      # or read_log(...)
    log.config.controller.m                    # the Config the session ran with
    c = log.cycles()                           # CycleRecord fields as arrays, one row a cycle
    c.t_s, c.v[:, 2], c.truth.p_B_W            # (n,), (n,), (n, 3)
    log.series("/controller/state")["dx"]      # (n, 6)

Files whose writer died (no summary, cut mid-record) read the same way: everything up to the
last complete chunk is there and ``log.truncated`` is True. Damaged chunks (bad CRC) are
skipped and reading goes on after them (``log.damaged``); ``log.describe()`` says what was
read in one line. Each ``series``/``cycles`` call
is one sequential pass over the file (results are cached), so memory holds only arrays.
"""

from __future__ import annotations

import contextlib
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from app.config import Config, validate
from app.errors import RecordingError
from app.recording import channels as ch
from app.recording.cycles import CycleSeries, build_cycles
from app.recording.decode import Decoder, decoder
from app.recording.flatten import Columns
from app.recording.scan import ScanResult, scan
from app.types.telemetry import Event

Series = dict[str, np.ndarray]


class SessionLog:
    """A session log opened for reading (use :meth:`open` or :func:`read_log`)."""

    def __init__(self, path: Path, found: ScanResult, events: list[Event], params: list[Any]):
        self.path = path
        self._found = found
        self.events: list[Event] = events
        """Events in log order."""
        self.params: list[tuple[float, dict[str, Any]]] = params
        """(t_s [s], parameters) every time the parameters were written."""
        self._series: dict[str, Series] = {}

    @classmethod
    def open(cls, path: str | Path) -> SessionLog:
        """Open ``path`` (one pass for metadata, attachments, events and parameters)."""
        events: list[Event] = []
        params: list[tuple[float, dict[str, Any]]] = []
        decoders: dict[int, Decoder] = {}

        def on_message(chan: Any, message: Any) -> None:
            msg = _decoder(decoders, chan, found)(message.data)
            if chan.topic == "/events":
                events.append(Event(msg["t_s"], msg["kind"], msg["message"], msg.get("data", {})))
            else:
                params.append((msg["t_s"], msg["params"]))

        found = ScanResult()
        scan(path, ("/events", "/parameters"), on_message, found)
        return cls(Path(path), found, events, params)

    # ------------------------------------------------------------------ file facts

    @property
    def topics(self) -> list[str]:
        """Topics that have a channel in the file, sorted."""
        return sorted({c.topic for c in self._found.channels.values()})

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages per topic."""
        return dict(self._found.message_counts)

    @property
    def schema_names(self) -> dict[str, str]:
        """Topic -> schema name (e.g. '/tf' -> 'foxglove.FrameTransforms')."""
        schemas = self._found.schemas
        return {c.topic: schemas[c.schema_id].name for c in self._found.channels.values()}

    @property
    def truncated(self) -> bool:
        """True when the file has no footer: its writer did not finish."""
        return self._found.truncated

    @property
    def damaged(self) -> bool:
        """True when records inside the file could not be read (skipped)."""
        return self._found.damaged

    @property
    def complete(self) -> bool:
        """True for a finished, undamaged log."""
        return self._found.complete

    @property
    def read_stats(self) -> ScanResult:
        """What the opening pass read: bytes, chunks, damage, messages per topic."""
        return self._found

    def describe(self) -> str:
        """One line: complete / truncated / damaged, and how much was read (bytes,
        messages, control cycles)."""
        return self._found.describe(cycles=self._found.message_counts.get(ch.BACKBONE_TOPIC, 0))

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """Every metadata record by name ('mgemu.session', 'mgemu.config', ...)."""
        return {k: dict(v) for k, v in self._found.metadata.items()}

    @property
    def session(self) -> dict[str, str]:
        """The 'mgemu.session' record: start_time_utc, version, rig, experiment, ..."""
        return dict(self._found.metadata.get(ch.SESSION_METADATA, {}))

    @property
    def t0_s(self) -> float:
        """Sample time of log time 0 [s]: t_s = t0_s + log_time / 1e9."""
        return float(self._found.metadata.get(ch.TIME_METADATA, {}).get("t0_s", 0.0))

    @property
    def t0_utc_ns(self) -> int:
        """Log time of sample time t0_s [ns since the epoch, UTC] (0 in logs before
        protobuf, whose log time 0 was t0_s)."""
        return int(self._found.metadata.get(ch.TIME_METADATA, {}).get("t0_utc_ns", 0))

    @property
    def attachments(self) -> dict[str, bytes]:
        """Attachment name -> contents."""
        return {k: bytes(a.data) for k, a in self._found.attachments.items()}

    @property
    def config_yaml(self) -> str:
        """The resolved configuration YAML the session ran with (from the attachment,
        whose CRC was checked, else from the metadata record)."""
        att = self._found.attachments.get(ch.CONFIG_ATTACHMENT)
        if att is not None:
            with contextlib.suppress(UnicodeDecodeError):
                return bytes(att.data).decode("utf-8")
        meta = self._found.metadata.get(ch.CONFIG_METADATA)
        if meta is not None and "yaml" in meta:
            return meta["yaml"]
        raise RecordingError(f"{self.path}: no '{ch.CONFIG_METADATA}' metadata nor config.yaml")

    @cached_property
    def config(self) -> Config:
        """The configuration, validated by app.config.validate."""
        try:
            data = yaml.safe_load(self.config_yaml) or {}
        except yaml.YAMLError as exc:
            raise RecordingError(f"{self.path}: the stored config is not YAML: {exc}") from None
        return validate(data)

    # ------------------------------------------------------------------ arrays

    def _load(self, topics: list[str]) -> None:
        wanted = [t for t in topics if t not in self._series]
        if not wanted:
            return
        names = self.schema_names
        t0 = (self.t0_s, self.t0_utc_ns)
        cols = {t: Columns(names.get(t, ch.TOPICS.get(t, "")), *t0) for t in wanted}
        decoders: dict[int, Decoder] = {}

        def on_message(chan: Any, message: Any) -> None:
            msg = _decoder(decoders, chan, self._found)(message.data)
            cols[chan.topic].add(msg, message.log_time, message.sequence)

        scan(self.path, wanted, on_message)
        for t, c in cols.items():
            self._series[t] = c.arrays()

    def series(self, topic: str) -> Series:
        """Every message of ``topic`` flattened into arrays, one row per message.

        Keys: ``t_s`` [s], ``log_time_ns``, ``sequence``, then the message fields (rules in
        :mod:`app.recording.flatten`). RecordingError if the file has no such topic.
        """
        if topic not in self.topics:
            raise RecordingError(
                f"{self.path}: no topic {topic!r}; topics: {', '.join(self.topics)}"
            )
        self._load([topic])
        return dict(self._series[topic])

    def cycles(self) -> CycleSeries:
        """The CycleRecord fields as arrays, one row per control cycle (see CycleSeries)."""
        if not self._found.message_counts.get(ch.BACKBONE_TOPIC):
            raise RecordingError(
                f"{self.path}: no control cycles (no {ch.BACKBONE_TOPIC} messages)"
            )
        present = [t for t in ch.CYCLE_TOPICS if t in self.topics and t != "/tf"]
        self._load(present)
        return build_cycles({t: self._series[t] for t in present})


def _decoder(cache: dict[int, Decoder], chan: Any, found: ScanResult) -> Decoder:
    """The (cached) decoder of a channel, from its encoding and its schema record."""
    dec = cache.get(chan.id)
    if dec is None:
        dec = cache[chan.id] = decoder(chan.message_encoding, found.schemas.get(chan.schema_id))
    return dec


def read_log(path: str | Path) -> SessionLog:
    """Open a session log (same as SessionLog.open)."""
    return SessionLog.open(path)
