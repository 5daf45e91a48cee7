r"""The recorder child process: ring entries and queued records -> LogSink, in order.

Records arrive on two paths, each in order: cycle rows in the shared ring, and everything
else (events, parameters, whole records, plus the layouts and strings the rows refer to)
on a queue. Each record has the producer's sequence number; the child writes them strictly
in that order (a queued record waits in ``held`` until the rows before it are written).
Consecutive cycle rows of one layout are handed to the sink together
(:meth:`~app.recording.sink.LogSink.write_rows`, up to BATCH at once), which writes them
with a few numpy calls instead of ~100 µs of Python per cycle.
Counters and flags go to the ring header; the first failure is sent back over a pipe.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import pickle
import queue
from typing import Any, NamedTuple

import numpy as np

from app.errors import RecordingError
from app.recording import ring as rg
from app.recording.sink import LogSink, LogSpec

IDLE_S = 0.05
"""Wait for new records when idle [s]: the ring is polled at this rate (queue messages wake
the child at once). Rows are written in runs (LogSink.write_rows), so a wake's fixed cost
is shared by the cycles that arrived since the last: at 1 kHz, polling every 50 ms instead
of 10 ms halves the child's CPU per cycle (57-70 µs instead of 123 µs, loaded machine).
Chunks still close every sink.FLUSH_S."""
BATCH = 512
"""Most records written between counter updates and file flushes."""


def _keep_off_the_loop() -> None:
    """Run the child off the engine's core, at normal priority.

    The engine process owns its core (app.cpu), so the child never competes with the
    1 kHz loop; it shares the other core with the console. It used to run at SCHED_IDLE
    (only spare CPU): on a loaded 2-core machine that starved it for seconds and a kill
    -9 of the child lost 2.5-3.3 s. At normal priority it takes its fair share and stays
    within milliseconds of the loop (benchmarks/bench_recording.py prints the lag).
    """
    from app.cpu import keep_off_engine_cpu

    with contextlib.suppress(OSError):
        keep_off_engine_cpu()


class _Undecodable(NamedTuple):
    """A ring entry that could not be turned back into a record."""

    error: RecordingError


class _Consumer:
    """Merges the ring and the queue by sequence number and writes to the sink."""

    def __init__(self, spec: LogSpec, ring: rg.Ring, q: Any) -> None:
        self.spec, self.ring, self.q = spec, ring, q
        self.hdr = ring.hdr
        self.sink: LogSink | None = None
        self.error: BaseException | None = None
        self.expected = 0
        self.final: int | None = None
        self.held: dict[int, Any] = {}
        self.layouts: dict[int, rg.RowLayout] = {}
        self.strings: dict[int, Any] = {}
        self.written = self.dropped = 0
        self.parent = mp.parent_process()

    def run(self) -> None:
        try:
            self.sink = LogSink(self.spec)
            if self.sink.live is not None:
                self.hdr[rg.LIVE_PORT] = self.sink.live.port
        except Exception as exc:
            self._fail(exc)
        self.hdr[rg.READY] = 1
        while self.final is None or self.expected < self.final:
            if self._batch():
                continue
            if not self._receive(IDLE_S):
                if not self._parent_alive():
                    while self._batch():  # the parent died: write what arrived, then finish
                        pass
                    break
                if self.sink is not None:
                    self.sink.flush()  # idle: close a chunk that is FLUSH_S old
        self._finish()

    def _batch(self) -> bool:
        """Write up to BATCH records that are next in order; True if any was."""
        n = 0
        while n < BATCH:
            k = self._next(BATCH - n)
            if not k:
                break
            n += k
        if n:
            if self.sink is not None:
                self.sink.flush()
            self._publish()
        return n > 0

    def _next(self, limit: int) -> int:
        """Write the record with the expected sequence number if it is here, with the
        cycle rows of the same layout that follow it in the ring (at most ``limit``
        records, written at once: LogSink.write_rows); the number of records written."""
        item = self.held.pop(self.expected, None)
        if item is not None:
            self._handle(item)
            self.expected += 1
            return 1
        row = self.ring.peek()
        if row is None or int(row[0]) != self.expected:
            return 0
        item = self._decode(row)
        self.ring.release()
        self.expected += 1
        if isinstance(item, _Undecodable) or self.sink is None or self.error is not None:
            self._handle(item)
            return 1
        lay, rows = item, [row]
        while len(rows) < limit and self.expected not in self.held:
            row = self.ring.peek()
            if row is None or int(row[0]) != self.expected or not self._known(row, lay):
                break
            rows.append(row)
            self.ring.release()
            self.expected += 1
        self._handle_rows(lay, np.stack(rows))
        return len(rows)

    def _known(self, row: np.ndarray, lay: rg.RowLayout) -> bool:
        """True if the row has layout ``lay`` (by id and length) and its strings are here."""
        return (
            self.layouts.get(int(row[1])) is lay
            and len(row) == lay.length
            and int(row[rg.BODY_HEADER + 1]) in self.strings
            and int(row[rg.BODY_HEADER + 2]) in self.strings
        )

    def _handle_rows(self, lay: rg.RowLayout, rows: np.ndarray) -> None:
        """Write cycle rows of one layout: at once when the sink can, else one by one."""
        assert self.sink is not None
        try:
            done = self.sink.write_rows(lay, rows, self.strings)
        except Exception as exc:  # kept, sent back, raised by the parent's close()
            self._fail(exc)
            self.dropped += len(rows)
            return
        if done:
            self.written += len(rows)
            return
        for row in rows:
            self._handle(rg.rebuild(row, lay, self.strings))

    def _decode(self, row: np.ndarray) -> Any:
        """The RowLayout of a ring entry's body (waits for it and its strings)."""
        lid = int(row[1])
        codes = (int(row[rg.BODY_HEADER + 1]), int(row[rg.BODY_HEADER + 2]))
        while lid not in self.layouts or not all(c in self.strings for c in codes):
            if not self._receive(IDLE_S) and not self._parent_alive():
                return _Undecodable(RecordingError("a row's layout never arrived"))
        lay = self.layouts[lid]
        if len(row) != lay.length:
            msg = f"ring entry of {len(row)} slots, its layout has {lay.length}"
            return _Undecodable(RecordingError(msg))
        return lay

    def _receive(self, timeout: float) -> bool:
        """Take one message from the queue (waiting up to timeout [s]); False if none."""
        try:
            kind, key, value = self.q.get(timeout=timeout)
        except queue.Empty:
            return False
        if kind == "item":
            self.held[key] = value
        elif kind == "layout":
            self.layouts[key] = value
        elif kind == "string":
            self.strings[key] = value
        else:  # "stop": key is the number of records accepted
            self.final = key
            if self.sink is not None:
                self.sink.close_live()  # free the port for the next log's server
        return True

    def _handle(self, item: Any) -> None:
        if self.error is not None or self.sink is None:
            self.dropped += 1
            return
        try:
            if isinstance(item, _Undecodable):
                raise item.error
            self.sink.write(item)
        except Exception as exc:  # kept, sent back, raised by the parent's close()
            self._fail(exc)
            self.dropped += 1
        else:
            self.written += 1

    def _fail(self, exc: BaseException) -> None:
        if self.error is None:
            self.error = exc
            self.hdr[rg.FAILED] = 1

    def _publish(self) -> None:
        self.hdr[rg.WRITTEN] = self.written
        self.hdr[rg.DROPPED] = self.dropped
        if self.sink is not None:
            self.hdr[rg.MESSAGES] = self.sink.messages
            self.ring.hdr_f[rg.LAST_T] = self.sink.last_t_s

    def _parent_alive(self) -> bool:
        return self.parent is None or self.parent.is_alive()

    def _finish(self) -> None:
        if self.sink is not None:
            try:
                self.sink.finish()
            except Exception as exc:
                self._fail(exc)
        self._publish()


def _picklable(exc: BaseException | None) -> BaseException | None:
    if exc is None:
        return None
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return RecordingError(repr(exc))
    return exc


def child_main(spec: LogSpec, ring_name: str, q: Any, result: Any) -> None:
    """Entry point of the recorder process."""
    _keep_off_the_loop()
    ring = rg.Ring.attach(ring_name)
    consumer = _Consumer(spec, ring, q)
    try:
        consumer.run()
    except BaseException as exc:  # keep the log's end and report, whatever happened
        consumer._fail(exc)
        consumer._finish()
    finally:
        with contextlib.suppress(Exception):
            result.send(_picklable(consumer.error))
            result.close()
        ring.hdr[rg.DONE] = 1
        del consumer
        ring.close()
