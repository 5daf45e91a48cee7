"""kill -9 of a headless run, of its recorder child, or of the engine process loses at
most 1 s of data: the log on disk (read back with app.recording.reader) reaches to within
1 s (sample time) of the last cycle the loop handed to the recorder before the kill, and
a run whose recorder was killed still prints its summary, saying the log is incomplete."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from app.config import load, to_yaml
from app.engine.messages import Command
from app.recording import read_log
from tests._wait import wait_until
from tests.recording.kill_driver import Clock, engine

pytestmark = [pytest.mark.slow, pytest.mark.realtime]

MAX_LOSS_S = 1.0
"""What issue 10 allows: data lost on a kill -9 [s of sample time]."""
KILL_AT_S = 2.0
"""Kill once the loop has handed this sample time to the recorder [s]."""
RUN_S = 3.0
"""Experiment duration of the runs [s] (past the kill, short for the suite)."""
DEADLINE_S = 600.0
"""Generous bound of every wait (a loaded 2-core machine) [s]."""
ROOT = Path(__file__).resolve().parents[2]


def wait_for(cond: Callable[[], object], what: str) -> None:
    wait_until(cond, DEADLINE_S, what)


def gone(pid: int) -> bool:
    """True once ``pid`` has exited (a zombie counts: it writes nothing more)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def last_cycle_t_s(path: Path) -> float:
    return float(read_log(path).cycles().t_s[-1])


def _run(clock_path: Path, out: Path) -> subprocess.Popen[str]:
    args = ["run", "astro_landing", "--set", f"experiment.duration_s={RUN_S}"]
    args += ["--out", str(out), "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "tests.recording.kill_driver", str(clock_path), *args]
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)


def _report(what: str, t_kill: float, t_last: float) -> None:
    print(f"\nkill -9 of {what}: kill at t = {t_kill:.3f} s, last cycle on disk "
          f"t = {t_last:.3f} s, lost {t_kill - t_last:.3f} s")  # fmt: skip


def test_kill_of_the_run_loses_at_most_1_s(tmp_path: Path) -> None:
    """kill -9 of `mgemu run`: its recorder child writes what is in the ring and
    finalizes the file; the log ends within 1 s of the last cycle the run produced."""
    clock_path, out = tmp_path / "clock", tmp_path / "run.mcap"
    clock = Clock(clock_path, create=True)
    proc = _run(clock_path, out)
    try:
        wait_for(lambda: clock.t_s >= KILL_AT_S or proc.poll() is not None, "the run")
        assert proc.poll() is None, "the run ended before the kill"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t_kill, child = clock.t_s, clock.recorder_pid
        wait_for(lambda: gone(child), "the recorder child to finish")
    finally:
        proc.kill()
        proc.wait()
    log = read_log(out)
    assert not log.truncated  # the orphaned child finished the file
    t_last = last_cycle_t_s(out)
    _report("the run", t_kill, t_last)
    assert t_kill - t_last <= MAX_LOSS_S


def test_kill_of_the_recorder_loses_at_most_1_s_and_the_summary_says_so(
    tmp_path: Path,
) -> None:
    """kill -9 of the recorder child mid-run: the run goes on and prints its whole
    summary with "log": complete false and the reason; the file (cut, no footer) reads
    back to within 1 s of the last cycle handed over before the kill."""
    clock_path, out = tmp_path / "clock", tmp_path / "rec.mcap"
    clock = Clock(clock_path, create=True)
    proc = _run(clock_path, out)
    try:
        wait_for(lambda: clock.t_s >= KILL_AT_S or proc.poll() is not None, "the run")
        assert proc.poll() is None, "the run ended before the kill"
        os.kill(clock.recorder_pid, signal.SIGKILL)
        t_kill = clock.t_s  # read after the kill: >= the true time, so the loss is an upper bound
        stdout, _ = proc.communicate(timeout=DEADLINE_S)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 0
    summary = json.loads(stdout)
    assert {"experiment", "emulation", "reference", "emulated_mass_kg", "fidelity"} <= set(summary)
    entry = summary["log"]
    assert entry["path"] == str(out) and entry["complete"] is False
    assert "died" in entry["reason"] and entry["records_dropped"] > 0
    log = read_log(out)
    assert log.truncated
    t_last = last_cycle_t_s(out)
    _report("the recorder child", t_kill, t_last)
    assert t_kill - t_last <= MAX_LOSS_S


def test_kill_of_the_engine_loses_at_most_1_s(tmp_path: Path) -> None:
    """kill -9 of the engine process (real-time loop, recording on): its recorder child
    writes the ring and finalizes the file; the log ends within 1 s of the last cycle."""
    cfg = load("astro_landing", [f"experiment.duration_s={RUN_S}"])
    clock_path, log_dir = tmp_path / "clock", tmp_path / "logs"
    clock = Clock(clock_path, create=True)
    ctx = mp.get_context("spawn")
    cmd_q, snap_q, reply_q, logs_q = ctx.Queue(), ctx.Queue(maxsize=8), ctx.Queue(), ctx.Queue()
    args = (str(clock_path), to_yaml(cfg), str(log_dir), cmd_q, snap_q, reply_q, logs_q)
    proc = ctx.Process(target=engine, args=args, name="mgemu-engine")
    proc.start()
    try:
        cmd_q.put(Command("start", {}, 1))
        wait_for(lambda: clock.t_s >= KILL_AT_S or not proc.is_alive(), "the engine")
        assert proc.is_alive(), "the engine ended before the kill"
        os.kill(proc.pid, signal.SIGKILL)
        proc.join()
        t_kill, child = clock.t_s, clock.recorder_pid
        wait_for(lambda: gone(child), "the recorder child to finish")
    finally:
        proc.kill()
        proc.join()
        for q in (cmd_q, snap_q, reply_q, logs_q):
            q.cancel_join_thread()
    (out,) = log_dir.glob("*.mcap")
    assert not read_log(out).truncated
    t_last = last_cycle_t_s(out)
    _report("the engine", t_kill, t_last)
    assert t_kill - t_last <= MAX_LOSS_S
