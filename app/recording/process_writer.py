r"""The process recorder: the control loop copies each cycle into shared memory, a child
process converts and writes MCAP, so message encoding never holds the loop's GIL.

The only recorder of mgemu (engine, headless runs, tests, benchmarks). Per ``write_cycle``
the loop flattens the record into one float64 entry of a :class:`~app.recording.ring.Ring`
(a few µs: one ``np.concatenate`` into the shared buffer). Layouts and strings (safety
state and reason) go over a ``multiprocessing`` queue once, as do events, parameters and
records that do not fit a float row (sent whole, pickled). Every record carries a sequence
number; the child (spawn context, normal priority, off the engine's core) rebuilds them in
that order and writes them with :class:`~app.recording.sink.LogSink`, which closes a chunk
at least every ``sink.FLUSH_S`` (0.25 s).

Nothing is lost: when the ring is full, entries wait in a local backlog (``backlog``)
that the next calls and close() move into the ring in order. A failure in the child is
kept, later records are dropped (counted), the file is finalized, and close() raises
RecordingError (:meth:`ProcessRecorder.finish` reports it as a :class:`~app.types.results.LogState`
instead). A child that died or stopped making progress makes close() give up after
``timeout`` s; its file reads back up to its last complete chunk. The child finalizes the
log on its own if the parent dies (kill -9 of a run or of the engine loses only what had
not reached the ring). ``lag_s`` says how far the file is behind the loop.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import multiprocessing as mp
import os
import sys
import time
import types
import weakref
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from app.errors import RecordingError
from app.recording import ring as rg
from app.recording.live import LiveSpec
from app.recording.messages import PreviewItem
from app.recording.process_child import child_main
from app.recording.sink import LogSpec
from app.types.execution import Attachment
from app.types.results import LogState
from app.types.telemetry import CycleRecord, Event

RING_BYTES = 8 * 1024 * 1024
"""Default ring size [bytes]: ~6000 cycles with truth + reference (6 s at 1 kHz). It
absorbs stalls of the child (disk, a busy core) without a backlog; how far the child may
fall behind is bounded by ``max_lag_s`` (free-running producers) or by the child's speed
(5-6x the 1 kHz rate, benchmarks/bench_recording.py)."""
CLOSE_TIMEOUT_S = 10.0
"""close(): give up when the child made no progress for this long [s]."""
START_TIMEOUT_S = 120.0
"""close(): how long a child that is still starting (importing) is waited for [s]."""
_POLL_S = 0.001

_open: weakref.WeakSet[ProcessRecorder] = weakref.WeakSet()


def closed_error(path: Path) -> RecordingError:
    """The error of writing to a closed recorder."""
    return RecordingError(f"session log {path} is closed; open a new recorder")


def failure_error(path: Path, written: int, dropped: int, exc: BaseException) -> RecordingError:
    """The error close() raises after a writing failure."""
    return RecordingError(
        f"session log {path}: writing failed after {written} records "
        f"({dropped} dropped): {exc!r}; the file holds what came before"
    )


@atexit.register
def _close_open_recorders() -> None:
    """Finalize logs left open at interpreter exit (before multiprocessing's own hook)."""
    for rec in list(_open):
        with contextlib.suppress(Exception):
            rec.close(timeout=2.0)


def _start(proc: Any) -> None:
    """Start ``proc``, also from a daemonic process (the engine process is one), without
    the parent's main module.

    multiprocessing refuses children of daemonic processes, lest they be orphaned; the
    recorder child watches its parent and finalizes the log when it dies, so the guard is
    lifted for this start only. A spawned child first imports the parent's main script
    (as ``__mp_main__``), and a script's imports (a benchmark's or a program's: mujoco,
    the compiled controller) took 1-2 s of the recorder's start-up, during which a
    free-running run waits for its log; the recorder needs nothing of it (its entry point
    and arguments are the recording package's), so spawn is shown an empty main module
    for this start.
    """
    me = mp.current_process()
    daemonic = me.daemon
    if daemonic:
        me._config["daemon"] = False  # type: ignore[attr-defined]
    main = sys.modules.get("__main__")
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        proc.start()
    finally:
        if main is None:
            del sys.modules["__main__"]
        else:
            sys.modules["__main__"] = main
        if daemonic:
            me._config["daemon"] = True  # type: ignore[attr-defined]


class ProcessRecorder:
    """Writes one session log (MCAP) from a child process; the loop side costs a few µs.

    Args:
        path: Output ``.mcap`` file (overwritten).
        config_yaml: The resolved configuration as YAML (``app.config.to_yaml``); stored as
            metadata ``mgemu.config`` (key ``yaml``) and attachment ``config.yaml``.
        metadata: Extra string pairs for the ``mgemu.session`` metadata record.
        decimate: Topic -> N: write that cycle topic every Nth cycle only.
        compression: 'zstd' (default), 'lz4' or 'none'.
        t0_s: Sample time of log time 0 [s]: log_time = publish_time = round((t_s - t0_s) *
            1e9) ns. None: min(0, floor(t_s of the first record)), so experiment time that
            starts negative (settle, launch) still fits MCAP's unsigned times. Stored in
            metadata ``mgemu.time`` (key ``t0_s``). A record earlier than t0_s fails the log.
        ring_bytes: Shared ring size [bytes].
        live: Also stream every message, as logged, to a Foxglove WebSocket server on
            (host, port) run by the recorder process (app.recording.live); None: no.
        max_lag_s: For free-running producers (headless simulated runs): write_cycle waits
            while the child is more than this far behind in sample time [s], so a kill -9
            of the child loses at most about max_lag_s + sink.FLUSH_S of data. None
            (real-time loops): never wait; the ring and the backlog absorb the child's lag.
    """

    def __init__(
        self,
        path: str | Path,
        config_yaml: str,
        metadata: dict[str, str] | None = None,
        *,
        decimate: Mapping[str, int] | None = None,
        compression: str = "zstd",
        t0_s: float | None = None,
        ring_bytes: int = RING_BYTES,
        max_lag_s: float | None = None,
        live: LiveSpec | None = None,
    ) -> None:
        spec = LogSpec.build(
            path,
            config_yaml,
            metadata,
            decimate=decimate,
            compression=compression,
            t0_s=t0_s,
            live=live,
        )
        self.path = spec.path
        if max_lag_s is not None and not (math.isfinite(max_lag_s) and max_lag_s > 0):
            raise RecordingError(f"max_lag_s must be > 0 s or None, got {max_lag_s!r}")
        self._max_lag_s = max_lag_s
        self._first_t_s = math.nan
        self._last_t_s = math.nan
        try:
            open(self.path, "wb").close()  # fail here, not in the child, if it cannot be made
        except OSError as exc:
            raise RecordingError(f"cannot create session log {self.path}: {exc}") from exc
        self._queued = 0
        self._dropped_loop = 0
        self._lost = 0
        """Accepted records the child never wrote nor dropped (it died or stalled)."""
        self._closed = False
        self._error: BaseException | None = None
        self._final: tuple[int, int, int, int] = (0, 0, 0, 0)
        """(written, dropped by the child, ring laps, messages) kept by close()."""
        self._backlog: deque[np.ndarray] = deque()
        self.backlog_peak = 0
        """Most entries ever waiting in the local backlog."""
        self._layouts: dict[tuple[Any, ...], rg.Packer] = {}
        self._strings: dict[Any, int] = {}
        ctx = mp.get_context("spawn")
        self._ring = rg.Ring.create(ring_bytes)
        self._hdr = self._ring.hdr
        self._hdr_f = self._ring.hdr_f
        self._q: Any = ctx.Queue()
        self._result_rx, result_tx = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=child_main,
            args=(spec, self._ring.name, self._q, result_tx),
            name="mgemu-recorder",
            daemon=True,
        )
        _start(self._proc)
        result_tx.close()
        _open.add(self)

    # ------------------------------------------------------------------ loop side

    def _next_seq(self) -> int | None:
        """Sequence number of a new record, or None (counted as dropped) after a failure."""
        if self._closed:
            raise closed_error(self.path)
        if self._hdr[rg.FAILED] or self._error is not None:
            self._dropped_loop += 1
            return None
        seq = self._queued
        self._queued += 1
        return seq

    def write_cycle(self, rec: CycleRecord) -> None:
        """Copy one control cycle into the ring (or the backlog); never blocks unless
        ``max_lag_s`` is set and the child is that far behind."""
        if self._max_lag_s is not None:
            self._wait_for_child(rec.t_s)
        seq = self._next_seq()
        if seq is None:
            return
        if math.isnan(self._first_t_s):
            self._first_t_s = rec.t_s
        self._last_t_s = rec.t_s
        try:
            key, arrays = rg.gather(rec)
            packer = self._layouts.get(key) or self._new_layout(key)
            sc = self._strings.get(rec.safety_state)
            if sc is None:
                sc = self._new_string(rec.safety_state)
            rc = self._strings.get(rec.safety_reason)
            if rc is None:
                rc = self._new_string(rec.safety_reason)
            head = (seq, rec.t_s, sc, rc)
            if self._backlog:
                self._drain_backlog()
            n = packer.length
            view = None if self._backlog else self._ring.reserve(n)
            if view is not None:
                packer.fill(view, head, arrays, rec)
                self._ring.publish()
            else:
                entry = np.empty(n)
                packer.fill(entry, head, arrays, rec)
                self._backlog.append(entry)
                self._on_backlog()
        except (AttributeError, TypeError, ValueError):  # not a plain float row: send it whole
            self._q.put(("item", seq, rec))

    def write_event(self, ev: Event) -> None:
        """Send an event to the child (never blocks)."""
        seq = self._next_seq()
        if seq is not None:
            self._q.put(("item", seq, ev))

    def write_params(self, t_s: float, params: dict[str, Any]) -> None:
        """Send the live parameters at time ``t_s`` [s] (call when they change)."""
        seq = self._next_seq()
        if seq is not None:
            self._q.put(("item", seq, (t_s, dict(params))))

    def write_preview(self, item: PreviewItem | Attachment) -> None:
        """Send a ``/preview/*`` record or an attachment (e.g. the plan YAML) to the child
        (never blocks)."""
        seq = self._next_seq()
        if seq is not None:
            self._q.put(("item", seq, item))

    def _written_t_s(self) -> float:
        """Sample time of the last cycle the child wrote (before its first: the first
        cycle accepted) [s]."""
        t = float(self._hdr_f[rg.LAST_T])
        return self._first_t_s if math.isnan(t) else t

    def _wait_for_child(self, t_s: float) -> None:
        """Wait while the child is more than max_lag_s behind ``t_s`` (and alive)."""
        limit = self._max_lag_s
        assert limit is not None
        if self._closed or not t_s - self._written_t_s() > limit:
            return
        hdr, last, t_last = self._hdr, -1, time.monotonic()
        while t_s - self._written_t_s() > limit:
            if hdr[rg.FAILED] or not self._proc.is_alive():
                return  # the next write counts the failure
            if int(hdr[rg.WRITTEN]) != last:
                last, t_last = int(hdr[rg.WRITTEN]), time.monotonic()
            stall = CLOSE_TIMEOUT_S if hdr[rg.READY] else START_TIMEOUT_S
            if time.monotonic() - t_last > stall:  # a stuck child must not stop the run
                self._max_lag_s = None
                return
            self._drain_backlog()
            time.sleep(_POLL_S)

    def _new_layout(self, key: tuple[Any, ...]) -> rg.Packer:
        lay = rg.layout_of(key)
        if lay.length + rg.FRAME > self._ring.capacity:
            raise ValueError("row longer than the ring")  # sent whole by write_cycle
        packer = rg.Packer(len(self._layouts), lay)
        self._q.put(("layout", packer.lid, lay))
        self._layouts[key] = packer
        return packer

    def _new_string(self, s: Any) -> int:
        code = len(self._strings)
        self._q.put(("string", code, s))
        self._strings[s] = code
        return code

    def _drain_backlog(self, limit: int = 64) -> None:
        """Move backlog entries into the ring, oldest first, while they fit (at most
        ``limit`` per call, so one control cycle never pays for a long backlog)."""
        ring, backlog = self._ring, self._backlog
        while backlog and limit > 0:
            limit -= 1
            entry = backlog[0]
            view = ring.reserve(len(entry))
            if view is None:
                return
            view[:] = entry
            ring.publish()
            backlog.popleft()

    def _on_backlog(self) -> None:
        self.backlog_peak = max(self.backlog_peak, len(self._backlog))
        if not self._proc.is_alive():  # a dead child would let the backlog grow forever
            self._error = self._error or RecordingError("the recorder process died")
            self._backlog.clear()  # counted as dropped by close()

    # ------------------------------------------------------------------ counters

    @property
    def queued(self) -> int:
        """Records accepted so far (cycles, events, parameters)."""
        return self._queued

    @property
    def written(self) -> int:
        """Records the child has written."""
        return int(self._hdr[rg.WRITTEN]) if not self._closed else self._final[0]

    @property
    def pending(self) -> int:
        """Records accepted but not yet written or dropped by the child (backlog included)."""
        return self._queued - self.written - self._child_dropped() - self._lost

    @property
    def dropped(self) -> int:
        """Records discarded because writing had failed (or the child died)."""
        return self._dropped_loop + self._child_dropped() + self._lost

    @property
    def backlog(self) -> int:
        """Entries waiting in the loop's process because the ring was full."""
        return len(self._backlog)

    @property
    def ring_laps(self) -> int:
        """Times the producer went round the ring."""
        return self._final[2] if self._closed else int(self._hdr[rg.HEAD]) // self._ring.capacity

    @property
    def ready(self) -> bool:
        """True once the child has started and opened the log (its start-up is over)."""
        return self._closed or bool(self._hdr[rg.READY])

    @property
    def writing(self) -> bool:
        """True once the child has written its first cycle (start-up is over)."""
        return self._closed or not math.isnan(float(self._hdr_f[rg.LAST_T]))

    @property
    def lag_s(self) -> float:
        """How far the file is behind the loop: sample time of the last cycle accepted
        minus that of the last cycle the child wrote [s] (0 before the first cycle)."""
        if self._closed or math.isnan(self._last_t_s):
            return 0.0
        return max(0.0, self._last_t_s - self._written_t_s())

    @property
    def messages(self) -> int:
        """MCAP messages written."""
        return int(self._hdr[rg.MESSAGES]) if not self._closed else self._final[3]

    @property
    def live_port(self) -> int | None:
        """Port of the live Foxglove WebSocket server once it serves (else None)."""
        port = 0 if self._closed else int(self._hdr[rg.LIVE_PORT])
        return port or None

    @property
    def cpu_s(self) -> float:
        """CPU time the recorder process has used so far (user + system) [s]; NaN when the
        OS does not tell (no /proc) or the process is gone."""
        try:
            with open(f"/proc/{self._proc.pid}/stat", encoding="ascii") as f:
                fields = f.read().rpartition(")")[2].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError, TypeError):
            return math.nan

    @property
    def error(self) -> BaseException | None:
        """The child's failure, if any (re-raised by close())."""
        return self._error

    def _child_dropped(self) -> int:
        return int(self._hdr[rg.DROPPED]) if not self._closed else self._final[1]

    def flush_wait(self, timeout: float | None = None) -> bool:
        """Wait until every record accepted so far was handed to MCAP [timeout in s].

        Returns False on timeout, if writing failed or if the child died.
        """
        if self._closed:
            return self._error is None
        target = self._queued
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            self._drain_backlog()
            if self.written + self._child_dropped() >= target:
                return not self._hdr[rg.FAILED] and self.written >= target
            if not self._proc.is_alive():
                return False
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(_POLL_S)

    # ------------------------------------------------------------------ closing

    def finish(self, timeout: float = CLOSE_TIMEOUT_S) -> LogState:
        """close(), but report instead of raising: whether the log is complete and why not
        (the child died, stalled or failed). Never raises RecordingError."""
        try:
            self.close(timeout)
        except RecordingError:
            pass
        err = self._error
        return LogState(
            path=str(self.path),
            complete=err is None,
            reason=None if err is None else f"{err}; {self.dropped} records not written",
            records_written=self.written,
            records_dropped=self.dropped,
        )

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> None:
        """Write everything accepted, finalize the file; RecordingError if writing failed.

        timeout: give up when the child has made no progress for this long [s] (it is then
        killed; the file holds what it wrote).
        """
        if self._closed:
            return
        stalled = self._wait(lambda: not self._backlog, timeout, drain=True)
        if not stalled:
            self._q.put(("stop", self._queued, None))
            stalled = self._wait(lambda: bool(self._hdr[rg.DONE]), timeout, drain=False)
        err = self._shutdown(stalled)
        if err is not None:
            raise err

    def _wait(self, done: Any, timeout: float, drain: bool) -> bool:
        """Poll until done(); True if the child died or made no progress for timeout s."""
        hdr, last, t_last = self._hdr, -1, time.monotonic()
        while not done():
            if drain:
                self._drain_backlog()
            progress = int(hdr[rg.TAIL]) + int(hdr[rg.WRITTEN]) + int(hdr[rg.DROPPED])
            if progress != last:
                last, t_last = progress, time.monotonic()
            if not self._proc.is_alive() and not done():
                return True
            limit = timeout if hdr[rg.READY] else max(timeout, START_TIMEOUT_S)
            if time.monotonic() - t_last > limit:
                return True
            time.sleep(_POLL_S)
        return False

    def _shutdown(self, stalled: bool) -> RecordingError | None:
        """Stop the child, keep the final counters, free the ring; the error to raise."""
        proc = self._proc
        if stalled:
            proc.kill()
        proc.join(timeout=5.0)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5.0)
        child_err = None
        with contextlib.suppress(EOFError, OSError):
            if self._result_rx.poll(0.1 if not stalled else 0):
                child_err = self._result_rx.recv()
        self._result_rx.close()
        hdr = self._hdr
        lost = self._queued - int(hdr[rg.WRITTEN]) - int(hdr[rg.DROPPED])
        self._final = (
            int(hdr[rg.WRITTEN]),
            int(hdr[rg.DROPPED]),
            self.ring_laps,
            int(hdr[rg.MESSAGES]),
        )
        self._closed = True
        self._backlog.clear()
        self._q.cancel_join_thread()
        self._q.close()
        del self._hdr, self._hdr_f
        self._ring.close()
        _open.discard(self)
        return self._close_error(stalled, child_err, lost)

    def _close_error(
        self, stalled: bool, child_err: BaseException | None, lost: int
    ) -> RecordingError | None:
        if child_err is not None:
            self._error = child_err
        elif stalled or lost:
            self._error = self._error or RecordingError(
                f"the recorder process died or stalled (exit code {self._proc.exitcode})"
            )
            self._lost = max(lost, 0)
        if self._error is None:
            return None
        err = failure_error(self.path, self._final[0], self.dropped, self._error)
        err.__cause__ = self._error
        return err

    def __enter__(self) -> ProcessRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
