"""One session log's MCAP writing (in the recorder child process).

- :class:`LogSpec`: the validated, picklable description of one log (checked in the
  caller, so a bad argument fails at construction, before the child process starts);
- :class:`LogSink`: turns records into protobuf messages (:mod:`app.recording.messages`;
  a cycle's through :mod:`app.recording.cycle_encoder`, runs of cycles straight from the
  ring's rows through :mod:`app.recording.block_encoder`)
  and writes them with ``mcap.writer.Writer`` (header, channels, times, decimation, footer).

Log times are UTC: the first record gets the wall-clock time at which the log was opened
(``LogSpec.open_utc_ns``) and later ones that plus their sample-time distance, so
log_time = t0_utc_ns + round((t_s - t0_s) * 1e9) (metadata ``mgemu.time``). A paced
session's log times follow the wall clock; a free-running one's keep sample-time spacing
from its real start. Foxglove's timeline shows the real date and time.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from mcap.writer import CompressionType

from app import __version__
from app.errors import RecordingError
from app.recording import block_encoder as be
from app.recording import channels as ch
from app.recording import messages as msgs
from app.recording import ring as rg
from app.recording.batch_writer import BatchWriter
from app.recording.cycle_encoder import CycleEncoder
from app.recording.live import LiveSpec, LiveStream
from app.types.execution import Attachment
from app.types.telemetry import CycleRecord, Event

if TYPE_CHECKING:
    from app.config import Config

log = logging.getLogger(__name__)

DEFAULT_DECIMATE: dict[str, int] = {}
"""Default thinning of heavy channels (none: the writer keeps up at full rate, see the
benchmark); pass e.g. ``decimate={"/tf": 10}`` to write /tf every 10th cycle."""
CHUNK_SIZE = 256 * 1024
"""Largest uncompressed chunk [bytes] (~50 cycles with truth and reference)."""
FLUSH_S = 0.25
"""A chunk is closed and handed to the OS once it spans this much sample time, or once its
first record is this old in wall time [s]: a writer killed mid-run (kill -9, power cut of
the process, not of the disk) loses at most the open chunk, i.e. <= FLUSH_S of data."""


def _check_decimate(decimate: Mapping[str, int] | None) -> dict[str, int]:
    out = dict(DEFAULT_DECIMATE if decimate is None else decimate)
    for topic, n in out.items():
        if topic not in ch.CYCLE_TOPICS or topic == ch.BACKBONE_TOPIC:
            known = ", ".join(t for t in ch.CYCLE_TOPICS if t != ch.BACKBONE_TOPIC)
            raise RecordingError(
                f"decimate: {topic!r} is not a topic that may be thinned; those are: {known}"
            )
        if not isinstance(n, int) or n < 1:
            raise RecordingError(f"decimate[{topic!r}]: must be an integer >= 1, got {n!r}")
    return out


def _parse_config(config_yaml: str) -> Config:
    """Validated Config of the YAML text (RecordingError if it is not YAML at all)."""
    from app.config import validate  # the caller's side only: the child never validates

    try:
        data = yaml.safe_load(config_yaml)
    except yaml.YAMLError as exc:
        raise RecordingError(f"config_yaml is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise RecordingError("config_yaml must be a YAML mapping (app.config.to_yaml output)")
    return validate(data)


def _session_metadata(rig: str, experiment: str, extra: dict[str, str]) -> dict[str, str]:
    """The ``mgemu.session`` record: start time (UTC, ISO 8601), version, rig, experiment."""
    now = dt.datetime.now(dt.UTC).isoformat()
    session = {
        "start_time_utc": now,
        "version": __version__,
        "rig": rig,
        "experiment": experiment,
        **extra,
    }
    bad = [k for k, v in session.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise RecordingError(f"metadata values must be strings; not for keys {bad}")
    return session


Item = Any
"""A record for the sink: a CycleRecord, an Event or a (t_s [s], parameters) pair."""


@dataclass(frozen=True)
class LogSpec:
    """Everything needed to write one session log, validated and picklable.

    Build it with :meth:`build` (RecordingError on a bad argument); a
    :class:`LogSink` writes the file from it, in this process (tests) or in the recorder child.
    """

    path: Path
    config_yaml: str
    session: dict[str, str]
    """The ``mgemu.session`` metadata record (start time taken at build)."""
    mount: msgs.MountChain
    decimate: dict[str, int]
    compression: str
    """Name of an ``mcap.writer.CompressionType`` member ('ZSTD', 'LZ4', 'NONE')."""
    t0_s: float | None
    open_utc_ns: int
    """UTC time the log was opened [ns since the epoch]: the log time of the first record."""
    live: LiveSpec | None = None
    """Also stream every message to a Foxglove WebSocket server there (None: no)."""

    @classmethod
    def build(
        cls,
        path: str | Path,
        config_yaml: str,
        metadata: dict[str, str] | None = None,
        *,
        decimate: Mapping[str, int] | None = None,
        compression: str = "zstd",
        t0_s: float | None = None,
        live: LiveSpec | None = None,
    ) -> LogSpec:
        """Check the recorder arguments (see :class:`~app.recording.ProcessRecorder`)."""
        cfg = _parse_config(config_yaml)
        dec = _check_decimate(decimate)
        if compression.upper() not in CompressionType.__members__:
            raise RecordingError(f"compression must be zstd, lz4 or none, got {compression!r}")
        if t0_s is not None and not math.isfinite(t0_s):
            raise RecordingError(f"t0_s must be finite, got {t0_s!r}")
        session = _session_metadata(cfg.rig, cfg.experiment.name, metadata or {})
        mount = msgs.MountChain.from_config(cfg)
        t0 = None if t0_s is None else float(t0_s)
        if live is not None and not (isinstance(live.port, int) and 0 <= live.port <= 65535):
            raise RecordingError(f"live port must be 0..65535, got {live.port!r}")
        opened = time.time_ns()
        comp = compression.upper()
        return cls(Path(path), config_yaml, session, mount, dec, comp, t0, opened, live)


class LogSink:
    """Writes records into one MCAP file (not thread-safe: one writer).

    Opening writes the header, the config metadata and attachment (and ``mgemu.time`` when
    t0_s is given). :meth:`write` raises on a record it cannot write (the file stays valid);
    :meth:`finish` writes the summary and footer and closes the file.
    """

    def __init__(self, spec: LogSpec) -> None:
        self.spec = spec
        self.messages = 0
        """MCAP messages written."""
        self._channels: dict[str, int] = {}
        self._topics: dict[int, str] = {}
        self._t0_s: float | None = None
        self._t0_utc_ns = 0
        self._n_cycles = 0
        self._encoder = CycleEncoder()
        self._blocks: dict[tuple[Any, ...], be.CycleTemplate | None] = {}
        """(layout, state, reason, timestamp varint lengths) -> template (None: refused)."""
        self._takes: dict[rg.RowLayout, bool] = {}
        """Whether a layout's cycles can be written from rows (write_rows)."""
        self._chunk_first_ns: int | None = None
        """Log time of the open chunk's first message (None: no open chunk)."""
        self._chunk_wall_s = 0.0
        """time.monotonic() at the open chunk's first message [s]."""
        self.last_t_s = math.nan
        """Sample time of the last record written [s]."""
        self.live: LiveStream | None = None
        """The Foxglove WebSocket server (spec.live), until close_live()."""
        try:
            self._file = open(spec.path, "wb")  # noqa: SIM115 - closed by finish()
        except OSError as exc:
            raise RecordingError(f"cannot create session log {spec.path}: {exc}") from exc
        comp = CompressionType[spec.compression]
        self._mcap = BatchWriter(self._file, chunk_size=CHUNK_SIZE, compression=comp)
        self._mcap.start(profile="", library=f"mgemu {__version__}")
        self._mcap.add_metadata(ch.CONFIG_METADATA, {"yaml": spec.config_yaml})
        self._mcap.add_metadata(ch.SESSION_METADATA, spec.session)
        wall_ns = time.time_ns()
        data = spec.config_yaml.encode("utf-8")
        self._mcap.add_attachment(wall_ns, wall_ns, ch.CONFIG_ATTACHMENT, "application/yaml", data)
        if spec.live is not None:
            try:
                self.live = LiveStream(spec.live)
            except RecordingError as exc:  # the log matters more than the live view
                log.warning("%s; logging without it", exc)

    def write(self, item: Item) -> None:
        """Write one record: a CycleRecord, an Event, a (t_s, parameters) pair, a
        ``/preview/*`` record or an Attachment."""
        if isinstance(item, CycleRecord):
            self._write_cycle(item)
        elif isinstance(item, msgs.PreviewItem):
            ns = self._time_ns(item.t_s)
            topic, msg = msgs.preview_message(item, msgs.stamp(ns))
            self._emit(topic, ns, msg)
        elif isinstance(item, Attachment):
            ns = self._time_ns(item.t_s)
            self._mcap.add_attachment(ns, ns, item.name, item.media_type, item.data)
        elif isinstance(item, Event):
            ns = self._time_ns(item.t_s)
            ts = msgs.stamp(ns)
            self._emit("/events", ns, msgs.event_message(item, ts))
            self._emit("/log", ns, msgs.log_message(item, ts))
        else:
            t_s, params = item
            ns = self._time_ns(t_s)
            self._emit("/parameters", ns, msgs.params_message(t_s, params, msgs.stamp(ns)))

    def flush(self) -> None:
        """Hand what was written to the OS; close the open chunk first if it is
        FLUSH_S old (wall time), so the file on disk is never more than FLUSH_S behind."""
        if self._chunk_first_ns is not None and time.monotonic() - self._chunk_wall_s >= FLUSH_S:
            self._close_chunk()
        else:
            self._file.flush()

    def _close_chunk(self) -> None:
        """Write the open chunk and its indexes, flush the file (mcap: Writer.flush)."""
        self._mcap.flush()
        self._chunk_first_ns = None

    def close_live(self) -> None:
        """Stop the live stream (the log goes on)."""
        live, self.live = self.live, None
        if live is not None:
            live.close()

    def finish(self) -> None:
        """Write the summary and footer, close the file (and the live stream)."""
        try:
            self.close_live()
            self._mcap.finish()
        finally:
            self._file.close()

    def _write_cycle(self, rec: CycleRecord) -> None:
        i = self._n_cycles
        self._n_cycles += 1
        skip = frozenset(t for t, n in self.spec.decimate.items() if i % n)
        ns = self._time_ns(rec.t_s)
        seq = i & 0xFFFFFFFF
        batch = [
            (self._channel(topic), msg)
            for topic, msg in self._encoder.messages(rec, ns, self.spec.mount, skip)
        ]
        self._chunk_time(ns)
        self._mcap.add_batch(batch, ns, seq)
        self.messages += len(batch)
        if self.live is not None:
            for cid, msg in batch:
                self.live.log(self._topics[cid], ns, msg)
        self.last_t_s = rec.t_s

    def write_rows(self, lay: rg.RowLayout, rows: np.ndarray, strings: dict[int, Any]) -> bool:
        """Write n cycles from ring bodies ``rows`` (n, lay.length) of layout ``lay`` at
        once (app.recording.block_encoder): the same bytes as write() of each rebuilt
        record. False, with nothing written, when they must go one by one instead: with
        decimation or the live stream, a layout the templates refuse, a time that is not
        finite or is earlier than t0_s."""
        t = rows[:, rg.BODY_HEADER]
        if self.spec.decimate or self.live is not None or not np.isfinite(t).all():
            return False
        t0 = self.spec.t0_s if self._t0_s is None else self._t0_s
        if t0 is not None and not (t >= t0).all():
            return False
        code = rows[:, rg.BODY_HEADER + 1 : rg.BODY_HEADER + 3].astype(np.int64)
        first = rg.rebuild(rows[0], lay, strings)
        if lay not in self._takes:
            self._takes[lay] = be.build(first, lay, 8, self.spec.mount, lambda _: 0) is not None
        if not self._takes[lay]:
            return False
        self._time_ns(first.t_s)  # first, as write() would: t0 and its metadata
        assert self._t0_s is not None
        ns = self._t0_utc_ns + np.rint((t - self._t0_s) * 1e9).astype(np.int64)
        ls, ln = be.stamps(ns)
        key = (((code[:, 0] * 65536 + code[:, 1]) * 16 + ls) * 16 + ln).tolist()
        ns_list = ns.tolist()
        # where write() of each record would close chunks (_chunk_time, add_batch)
        segments: list[tuple[int, int, bool, be.CycleTemplate]] = []
        """(first row, end row, close the open chunk first, template)."""
        first_ns, count = self._chunk_first_ns, 0
        seg_start, close, tpl = 0, False, None
        for i in range(len(rows)):
            timed_out = first_ns is not None and ns_list[i] - first_ns >= FLUSH_S * 1e9
            if first_ns is None or timed_out:
                first_ns, count = ns_list[i], 0 if timed_out else count
            new_key = i == 0 or key[i] != key[i - 1]
            if i > seg_start and (timed_out or new_key):
                assert tpl is not None
                segments.append((seg_start, i, close, tpl))
                seg_start = i
            if i == seg_start:
                close = timed_out
            if new_key:
                rec = first if i == 0 else rg.rebuild(rows[i], lay, strings)
                tpl = self._block_template(lay, rec, (int(ls[i]), int(ln[i])))
                if i == 0 and not timed_out:  # with the channels it may have registered
                    count = self._mcap.open_chunk_bytes
            assert tpl is not None
            count += tpl.size
            if count > CHUNK_SIZE:  # add_batch would close the chunk after this cycle
                segments.append((seg_start, i + 1, close, tpl))
                seg_start, close, count = i + 1, False, 0
        if seg_start < len(rows):
            assert tpl is not None
            segments.append((seg_start, len(rows), close, tpl))
        for a, b, close_first, tpl in segments:
            if close_first:
                self._close_chunk()
            if self._chunk_first_ns is None:
                self._chunk_first_ns, self._chunk_wall_s = ns_list[a], time.monotonic()
            seq = (self._n_cycles + np.arange(a, b)) & 0xFFFFFFFF
            ts = be.stamp_bytes(ns[a:b], int(ls[a]), int(ln[a]))
            data = tpl.fill(rows[a:b], ns[a:b], ts, seq, self.spec.mount)
            cids = [self._channels[t] for t in tpl.topics]
            self._mcap.add_block(data, cids, tpl.starts, ns[a:b])
            self.messages += (b - a) * len(cids)
        self._n_cycles += len(rows)
        self.last_t_s = float(t[-1])
        return True

    def _block_template(
        self, lay: rg.RowLayout, rec: CycleRecord, lengths: tuple[int, int]
    ) -> be.CycleTemplate | None:
        """The block template of cycles like rec with timestamp varints of these lengths
        (built, and its channels registered in message order, on first use)."""
        key = (lay, rec.safety_state, rec.safety_reason, *lengths)
        if key not in self._blocks:
            ts_len = 4 + lengths[0] + lengths[1]
            self._blocks[key] = be.build(rec, lay, ts_len, self.spec.mount, self._channel)
        return self._blocks[key]

    def _set_t0(self, t_first_s: float) -> None:
        """Fix t0_s and t0_utc_ns at the first record (sample time t_first_s [s])."""
        t0 = self.spec.t0_s
        finite = math.isfinite(t_first_s)
        if t0 is None:
            t0 = min(0.0, float(math.floor(t_first_s))) if finite else 0.0
        ahead_ns = round((t_first_s - t0) * 1e9) if finite and t_first_s >= t0 else 0
        self._t0_s, self._t0_utc_ns = t0, self.spec.open_utc_ns - ahead_ns
        meta = {"t0_s": repr(t0), "t0_utc_ns": str(self._t0_utc_ns)}
        self._mcap.add_metadata(ch.TIME_METADATA, meta)

    def _time_ns(self, t_s: float) -> int:
        if self._t0_s is None:
            self._set_t0(t_s)
        assert self._t0_s is not None
        return msgs.time_ns(t_s, self._t0_s, self._t0_utc_ns)

    def _emit(self, topic: str, ns: int, msg: bytes, seq: int = 0) -> None:
        """One message; ``seq`` is the cycle index (mod 2**32) on per-cycle topics."""
        cid = self._channel(topic)
        self._chunk_time(ns)
        self._mcap.add_message(cid, log_time=ns, data=msg, publish_time=ns, sequence=seq)
        self.messages += 1
        if self.live is not None:
            self.live.log(topic, ns, msg)

    def _chunk_time(self, ns: int) -> None:
        """Before a message at log time ``ns``: close the open chunk if it spans FLUSH_S."""
        first = self._chunk_first_ns
        if first is None:
            self._chunk_first_ns, self._chunk_wall_s = ns, time.monotonic()
        elif ns - first >= FLUSH_S * 1e9:
            self._close_chunk()
            self._chunk_first_ns, self._chunk_wall_s = ns, time.monotonic()

    def _channel(self, topic: str) -> int:
        """Channel id of ``topic`` (registered on first use)."""
        cid = self._channels.get(topic)
        return self._register(topic) if cid is None else cid

    def _register(self, topic: str) -> int:
        name = ch.TOPICS[topic]
        sid = self._mcap.register_schema(name, ch.SCHEMA_ENCODING, ch.schema_bytes(name))
        cid = self._mcap.register_channel(topic, ch.MESSAGE_ENCODING, sid)
        self._channels[topic] = cid
        self._topics[cid] = topic
        if self.live is not None:
            self.live.channel(topic, name, ch.MESSAGE_ENCODING, ch.schema_bytes(name))
        self._mcap.add_metadata(
            f"{ch.CHANNEL_METADATA_PREFIX}{cid}",
            {"topic": topic, "schema_id": str(sid), "schema_name": name},
        )
        return cid
