"""Session-log recorder timing: the ProcessRecorder's loop side and writer, against baselines.

Prints, for the process recorder (shared ring + child process)
- µs per write_cycle call (loop side) in a burst, against a bare SimpleQueue.put baseline;
- the writer's throughput [cycles/s] and its ratio to a 1 kHz loop, with and without
  truth + reference, and with /tf decimated; file size per cycle (= kB/s at 1 kHz) and
  the recorder process's CPU time per cycle (ProcessRecorder.cpu_s);
- in a paced 1 kHz loop: write_cycle p50 / p99 / max and the loop's wake-up lateness past
  each deadline (p99 / p99.9 / max) with no recorder and with the process recorder.

With --engine: the same lateness for a 1 kHz loop of real ``Session.step()`` cycles
(astro_landing with the reference world), without and with the recorder.

With --lag: how far the file is behind the loop (``ProcessRecorder.lag_s``, sample time
[s], sampled every cycle) for real ``Session.step()`` cycles, paced at 1 kHz (the engine)
and free-running as fast as the machine allows (``mgemu run``) without and with
``max_lag_s``; the budget of issue 10 is 1 s.

Run from the repository root (it draws its records from tests/recording/synth.py):
python3 -m benchmarks.bench_recording [--cycles 5000] [--work-us 300] [--engine|--lag]
"""

from __future__ import annotations

import argparse
import queue
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.config import Config, to_yaml
from app.recording import ProcessRecorder
from app.types.telemetry import CycleRecord
from tests.recording.synth import smooth_cycles

RECORDERS: dict[str, type] = {"process": ProcessRecorder}


def make_cycles(n: int, truth: bool, seed: int = 0) -> list[CycleRecord]:
    """Smooth signals plus sensor-like noise (compresses like a real session); truth:
    the body truth and the reference world in every cycle, else neither."""
    return smooth_cycles(n, seed=seed, reference_until=n, truth=truth)


def put_baseline_us(recs: list[CycleRecord]) -> float:
    """µs per bare SimpleQueue.put of the same objects."""
    q: queue.SimpleQueue[CycleRecord] = queue.SimpleQueue()
    t0 = time.perf_counter()
    for r in recs:
        q.put(r)
    return (time.perf_counter() - t0) / len(recs) * 1e6


def _warm(rec: ProcessRecorder, r: CycleRecord) -> None:
    """One cycle written and flushed: the writer (child process) is running."""
    rec.write_cycle(r)
    assert rec.flush_wait(timeout=600)


def throughput(
    cls: type, recs: list[CycleRecord], path: Path, **kw: object
) -> tuple[float, float, float, float]:
    """(µs per write_cycle in a burst, writer cycles/s, bytes per cycle, recorder-process
    CPU µs per cycle)."""
    with cls(path, to_yaml(Config()), **kw) as rec:
        _warm(rec, recs[0])
        cpu0 = rec.cpu_s
        t0 = time.perf_counter()
        for r in recs[1:]:
            rec.write_cycle(r)
        t1 = time.perf_counter()
        assert rec.flush_wait(timeout=600)
        t2 = time.perf_counter()
        cpu = rec.cpu_s - cpu0
    n = len(recs) - 1
    return (t1 - t0) / n * 1e6, n / (t2 - t0), path.stat().st_size / len(recs), cpu / n * 1e6


class _NoRecorder:
    """Baseline: a loop with no recorder."""

    def write_cycle(self, rec: CycleRecord) -> None:
        pass

    def close(self) -> None:
        pass


def _spin(seconds: float) -> None:
    """Busy Python work holding the GIL for ``seconds`` (stands in for the control cycle)."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def paced(
    recs: list[CycleRecord],
    cls: type | None,
    path: Path,
    rate_hz: float = 1000.0,
    work_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """A loop paced at rate_hz (sleep to the deadline) doing ``work_s`` of work and one
    write_cycle each cycle.

    Returns the write_cycle call durations and the loop's wake-up lateness past each
    deadline [µs]; cls None: no recorder (baseline).
    """
    dt = 1.0 / rate_hz
    durations, late = np.empty(len(recs)), np.empty(len(recs))
    rec: Any = _NoRecorder() if cls is None else cls(path, to_yaml(Config()))
    if cls is not None:
        _warm(rec, recs[0])
    deadline = time.perf_counter()
    for i, r in enumerate(recs):
        deadline += dt
        if work_s:
            _spin(work_s)
        t0 = time.perf_counter()
        rec.write_cycle(r)
        durations[i] = time.perf_counter() - t0
        pause = deadline - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
        late[i] = time.perf_counter() - deadline
        deadline = max(deadline, time.perf_counter() - dt)  # measure per-cycle delay only
    rec.close()
    return durations * 1e6, late * 1e6


def paced_engine(cls: type | None, path: Path, cycles: int) -> np.ndarray:
    """Wake-up lateness [µs] of a 1 kHz loop of real Session.step() calls (astro_landing
    with the reference world) recording with ``cls`` (None: no recorder)."""
    from app import config
    from app.engine.session import Session

    cfg = config.load("astro_landing", ["loop.pacing=free"])
    rec = None if cls is None else cls(path, config.to_yaml(cfg), {}, t0_s=-10.0)
    s = Session(cfg, recorder=rec)
    s.start()
    while s.t_s < 0.05:
        s.step()
    if rec is not None:
        assert rec.flush_wait(timeout=600)
    late = np.empty(cycles)
    deadline = time.perf_counter()
    for i in range(cycles):
        deadline += 1e-3
        s.step()
        pause = deadline - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
        late[i] = time.perf_counter() - deadline
        deadline = max(deadline, time.perf_counter() - 1e-3)  # measure per-cycle delay only
    s.rig.close()
    if rec is not None:
        rec.close()
    return late * 1e6


def lag_run(
    path: Path, cycles: int, paced: bool, max_lag_s: float | None, idle: bool = False
) -> tuple[np.ndarray, np.ndarray, float]:
    """Lag samples [s] of a Session.step loop recording every cycle, whether the child
    had started writing at each, and the loop's cycle rate [Hz]; paced: 1 kHz deadlines,
    else free-running; idle: the child at SCHED_IDLE (the baseline: how it ran before)."""
    import os

    from app import config
    from app.engine.session import Session

    cfg = config.load("astro_landing", ["loop.pacing=free", "experiment.duration_s=600"])
    rec = ProcessRecorder(path, config.to_yaml(cfg), {}, t0_s=-10.0, max_lag_s=max_lag_s)
    if idle:
        os.sched_setscheduler(rec._proc.pid, os.SCHED_IDLE, os.sched_param(0))
    s = Session(cfg, recorder=rec, keep_history=False)
    s.start()
    lag = np.empty(cycles)
    started = np.zeros(cycles, bool)
    t0 = deadline = time.perf_counter()
    for i in range(cycles):
        s.step()
        lag[i], started[i] = rec.lag_s, rec.writing
        if paced:
            deadline += 1e-3
            pause = deadline - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
    rate = cycles / (time.perf_counter() - t0)
    s.rig.close()
    rec.close()
    return lag, started, rate


def lag_main(cycles: int) -> None:
    """--lag: the recorder's lag behind real Session.step cycles."""
    print(
        f"recorder lag behind the loop (sample time), {cycles} Session.step cycles, astro_landing:"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for label, paced_, max_lag, idle in (
            ("paced 1 kHz, child SCHED_IDLE (before)", True, None, True),
            ("paced 1 kHz (engine)", True, None, False),
            ("free-running, no max_lag_s", False, None, False),
            ("free-running, max_lag_s 0.5 (mgemu run)", False, 0.5, False),
        ):
            lag, started, rate = lag_run(Path(tmp) / "l.mcap", cycles, paced_, max_lag, idle)
            caught_up = np.flatnonzero(started & (lag < 0.05))  # start-up backlog written
            steady = lag[caught_up[0] :] if len(caught_up) else lag[:0]
            p50, p99, mx = np.percentile(steady, [50, 99, 100]) if len(steady) else [np.nan] * 3
            print(
                f"  {label:40s} loop {rate:5.0f} Hz; start-up (child importing): lag up to "
                f"{lag.max() * 1e3:6.1f} ms; caught up after {len(lag) - len(steady)} cycles, "
                f"then p50 {p50 * 1e3:5.1f} ms, p99 {p99 * 1e3:5.1f} ms, max {mx * 1e3:5.1f} ms "
                f"({mx:5.3f}x the 1 s budget)"
            )


def engine_main(cycles: int, rounds: int) -> None:
    """--engine: lateness of the real engine cycle, no recorder / process recorder."""
    late: dict[str, list[np.ndarray]] = {"no recorder": [], **{k: [] for k in RECORDERS}}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            for name, cls in (("no recorder", None), *RECORDERS.items()):
                late[name].append(paced_engine(cls, Path(tmp) / "e.mcap", cycles))
    print(
        f"paced 1 kHz loop of Session.step (astro_landing + reference), {cycles} cycles x "
        f"{rounds} interleaved rounds (median over rounds):"
    )
    for name, runs in late.items():
        q50, q99, q999, mx = np.median([np.percentile(x, [50, 99, 99.9, 100]) for x in runs], 0)
        over = np.median([np.mean(x > 1000.0) * 100 for x in runs])
        print(
            f"  wake-up lateness, {name:11s}: p50 {q50:6.1f} µs, p99 {q99:7.1f} µs, "
            f"p99.9 {q999:7.1f} µs, max {mx:7.1f} µs, late > 1 ms in {over:4.1f} % of cycles"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--paced-cycles", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=3, help="interleaved paced rounds")
    ap.add_argument("--work-us", type=float, default=0.0, help="loop work per cycle [µs]")
    ap.add_argument(
        "--switch-interval",
        type=float,
        default=None,
        help="sys.setswitchinterval for the run [s] (Python default 0.005)",
    )
    ap.add_argument("--engine", action="store_true", help="pace real Session.step cycles instead")
    ap.add_argument("--lag", action="store_true", help="the recorder's lag behind Session.step")
    args = ap.parse_args()
    if args.lag:
        lag_main(args.cycles)
        return
    if args.engine:
        engine_main(min(args.paced_cycles, args.cycles), args.rounds)
        return
    n = args.cycles
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)
    full, bare = make_cycles(n, truth=True), make_cycles(n, truth=False)
    base = put_baseline_us(full)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        print(
            f"{n} cycles; switch interval {sys.getswitchinterval() * 1e3:g} ms; "
            f"baseline SimpleQueue.put: {base:.2f} µs"
        )
        for name, cls in RECORDERS.items():
            for label, recs, kw in (
                ("truth+reference", full, {}),
                ("truth+reference, /tf every 10th", full, {"decimate": {"/tf": 10}}),
                ("no truth (hardware-like)", bare, {}),
            ):
                us, cps, bpc, cpu = throughput(cls, recs, d / "t.mcap", **kw)
                print(
                    f"{name:7s} {label:32s} write_cycle {us:6.2f} µs ({us / base:5.1f}x put)  "
                    f"writer {cps:6.0f} cycles/s ({cps / 1000:4.1f}x 1 kHz)  {bpc:5.0f} B/cycle "
                    f"= {bpc:5.0f} kB/s at 1 kHz, recorder CPU {cpu:6.1f} µs/cycle"
                )
        m = min(args.paced_cycles, n)
        print(
            f"paced 1 kHz loop, truth+reference, {m} cycles x {args.rounds} interleaved rounds, "
            f"{args.work_us:g} µs of loop work per cycle (median over rounds):"
        )
        dur: dict[str, list[np.ndarray]] = {name: [] for name in RECORDERS}
        late: dict[str, list[np.ndarray]] = {"no recorder": [], **{k: [] for k in RECORDERS}}
        for _ in range(args.rounds):
            for name, cls in (("no recorder", None), *RECORDERS.items()):
                du, la = paced(full[:m], cls, d / "p.mcap", work_s=args.work_us * 1e-6)
                late[name].append(la)
                if cls is not None:
                    dur[name].append(du)
        for name, runs in dur.items():
            p50, p99, mx = np.median([np.percentile(x, [50, 99, 100]) for x in runs], axis=0)
            print(
                f"  write_cycle, {name:11s}: p50 {p50:6.2f} µs, p99 {p99:6.2f} µs, max {mx:7.1f} µs"
            )
        for name, runs in late.items():
            q50, q99, q999, mx = np.median(
                [np.percentile(x, [50, 99, 99.9, 100]) for x in runs], axis=0
            )
            print(
                f"  wake-up lateness, {name:11s}: p50 {q50:6.1f} µs, p99 {q99:7.1f} µs, "
                f"p99.9 {q999:7.1f} µs, max {mx:7.1f} µs"
            )


if __name__ == "__main__":
    main()
