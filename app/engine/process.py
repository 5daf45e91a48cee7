r"""The engine process and the console's handle on it.

The engine runs alone in its own process (a 60 Hz viser thread in the same process as
the 1 kHz loop raised its p99 period from 1.0 to ~2.5 ms through GIL contention). The
console sends :class:`Command` objects on a queue and receives the newest
:class:`Snapshot` through another; it never calls into the rig.
"""

from __future__ import annotations

import gc
import logging
import multiprocessing as mp
import queue
import signal
import time
from pathlib import Path
from typing import Any

import yaml

from app.config import Config, to_yaml, validate
from app.cpu import pin_to_engine_cpu
from app.engine.loop import PeriodStats, RateLoop
from app.engine.messages import Command, Reply, Snapshot
from app.recording.live import LiveSpec

log = logging.getLogger(__name__)


def engine_main(
    cfg_yaml: str,
    log_dir: str,
    cmd_q: Any,
    snap_q: Any,
    reply_q: Any,
    logs_q: Any,
    live: LiveSpec | None = None,
) -> None:
    """Entry point of the engine process: commands, one cycle, snapshots, repeat
    (``live``: stream each log to Foxglove there, see app.recording.live)."""
    from app.engine.engine import Engine

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the console process handles Ctrl-C
    pin_to_engine_cpu()  # a core of its own: console, browsers, recorder stay on the others
    cfg = validate(yaml.safe_load(cfg_yaml))
    engine = Engine(cfg, Path(log_dir), live=live)
    # The cyclic garbage collector pauses for milliseconds at random cycles; the loop's
    # per-cycle objects hold no reference cycles, so it is frozen here and run on resets.
    gc.collect()
    gc.freeze()
    gc.disable()
    loop = RateLoop(cfg.loop.dt)
    snap_period = 1.0 / cfg.console.snapshot_hz
    next_snap = time.perf_counter()
    rate_t0, rate_n, rate_hz, rtf = time.perf_counter(), 0, 0.0, 0.0
    known_logs = 0
    parent = mp.parent_process()
    stats: PeriodStats | None = None
    try:
        while True:
            while True:  # every pending command, before this cycle's step
                try:
                    cmd: Command = cmd_q.get_nowait()
                except queue.Empty:
                    break
                reply = engine.handle(cmd)
                reply_q.put(reply)
                if cmd.kind == "shutdown":
                    return
                next_snap = 0.0  # show the command's effect at once
                if cmd.kind in ("start", "reset", "set_experiment", "ack_fault"):
                    gc.collect()  # not time-critical here: the world was just rebuilt
                    loop.reset()
            moved = engine.tick()
            rate_n += moved
            now = time.perf_counter()
            if now - rate_t0 >= 1.0:
                if parent is not None and not parent.is_alive():
                    return  # the console died without closing us: stop the arm, exit
                rate_hz = rate_n / (now - rate_t0)
                # sim time over wall time, from cycles stepped (0 when nothing ran)
                rtf = rate_n * engine.session.dt / (now - rate_t0)
                rate_t0, rate_n = now, 0
                stats = loop.stats()  # once a second: percentiles over the history cost ~ms
            if now >= next_snap:
                next_snap = now + snap_period
                running = engine.running
                try:
                    snap_q.put_nowait(
                        engine.snapshot(rate_hz if running else 0.0, rtf if running else 0.0, stats)
                    )
                except queue.Full:
                    pass  # the console is behind; it only wants the newest anyway
            if len(engine.logs) != known_logs:
                known_logs = len(engine.logs)
                logs_q.put([str(p) for p in engine.logs])
            if engine.pacing == "realtime" or not engine.running:
                missed0 = loop.missed
                loop.wait()
                if moved:  # per run: only deadlines missed while the world steps count
                    engine.missed_deadlines += loop.missed - missed0
            else:
                loop.reset()
    finally:
        engine.close()


class EngineHandle:
    """The console's handle on the engine process."""

    def __init__(self, cfg: Config, log_dir: Path, live: LiveSpec | None = None) -> None:
        self.cfg = cfg
        self.log_dir = Path(log_dir)
        self.live = live
        ctx = mp.get_context("spawn")
        self._ctx = ctx
        self._cmd_q = ctx.Queue()
        self._snap_q = ctx.Queue(maxsize=8)
        self._reply_q = ctx.Queue()
        self._logs_q = ctx.Queue()
        self._proc: Any = None
        self._latest: Snapshot | None = None
        self._logs: list[Path] = []
        self._seq = 0

    def start(self) -> None:
        self._proc = self._ctx.Process(
            target=engine_main,
            args=(
                to_yaml(self.cfg),
                str(self.log_dir),
                self._cmd_q,
                self._snap_q,
                self._reply_q,
                self._logs_q,
                self.live,
            ),
            name="mgemu-engine",
            # Not daemonic: the engine starts children of its own (the MCAP writer, the fake
            # devices). It stops on "shutdown", on close(), or when its parent dies.
            daemon=False,
        )
        self._proc.start()

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def send(self, cmd: Command) -> int:
        """Queue a command; returns its sequence number (echoed in the Reply)."""
        self._seq += 1
        self._cmd_q.put(Command(cmd.kind, dict(cmd.payload), cmd.seq or self._seq))
        return cmd.seq or self._seq

    def latest_snapshot(self) -> Snapshot | None:
        """The newest snapshot (samples of the skipped ones are merged in)."""
        from app.engine.messages import Samples

        got: list[Snapshot] = []
        while True:
            try:
                got.append(self._snap_q.get_nowait())
            except queue.Empty:
                break
        if not got:
            return self._latest
        if len(got) > 1:
            import dataclasses

            import numpy as np

            parts = [g.samples for g in got]
            merged = Samples(
                *(
                    np.concatenate([getattr(p, f.name) for p in parts])
                    for f in dataclasses.fields(Samples)
                )
            )
            got[-1] = dataclasses.replace(got[-1], samples=merged)
        self._latest = got[-1]
        return self._latest

    def replies(self) -> list[Reply]:
        out = []
        while True:
            try:
                out.append(self._reply_q.get_nowait())
            except queue.Empty:
                return out

    def log_files(self) -> list[Path]:
        while True:
            try:
                self._logs = [Path(p) for p in self._logs_q.get_nowait()]
            except queue.Empty:
                return list(self._logs)

    def close(self, timeout_s: float = 5.0) -> None:
        if self._proc is None:
            return
        if self._proc.is_alive():
            self._cmd_q.put(Command("shutdown", {}, 0))
            self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(1.0)
        self._proc = None
