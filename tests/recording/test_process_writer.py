"""The process recorder writes the same messages as the sink fed directly, loses nothing
when its ring is full or its child is paused, and reports child failures and deaths on
close()."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from app.config import Config, to_yaml
from app.errors import RecordingError
from app.recording import ProcessRecorder, proto, read_log
from app.recording import ring as rg
from app.recording.sink import CHUNK_SIZE, LogSink, LogSpec
from app.types.results import to_builtins
from app.types.telemetry import CycleRecord
from tests._wait import wait_until
from tests.recording import synth

pytestmark = pytest.mark.realtime

N = 90
CFG = to_yaml(Config())


def _odd_records() -> list[CycleRecord]:
    """Records off the fast path: other dtypes, NaN/inf, new strings and extra keys, a
    list instead of an array (sent whole), a 2-D array where 1-D is expected."""
    base = synth.cycles(6, seed=3)
    w = base[0].wrench_raw_S.copy()
    w[1], w[4] = np.nan, -np.inf
    return [
        dataclasses.replace(base[0], wrench_raw_S=w, safety_state="FAULT", extra={}),
        dataclasses.replace(base[1], q_arm_rad=np.arange(7), dx=base[1].dx.astype(np.float32)),
        dataclasses.replace(base[2], p_tip_W=[0.1, 0.2, 0.3], safety_reason="watchdog"),
        dataclasses.replace(base[3], v=base[3].v.reshape(2, 3), extra={"a": 1.0, "b": 2}),
        dataclasses.replace(base[4], extra={"a": np.float64(3.5), "b": True}),
    ]


def _inputs() -> list[tuple[str, Any]]:
    """Cycles of every layout, odd records, events and parameters interleaved."""
    recs = synth.cycles(N)
    items: list[tuple[str, Any]] = [("event", synth.events()[0])]
    items += [("cycle", r) for r in recs[:40]]
    items += [("params", p) for p in synth.params()]
    items += [("cycle", r) for r in _odd_records()]
    items += [("event", e) for e in synth.events()[1:]]
    items += [("cycle", dataclasses.replace(r, t_s=r.t_s + 0.04)) for r in recs[45:]]
    return items


def _write(cls: type, path: Path, items: list[tuple[str, Any]], **kw: Any) -> Any:
    with cls(path, CFG, {"operator": "alice"}, **kw) as rec:
        for kind, x in items:
            if kind == "cycle":
                rec.write_cycle(x)
            elif kind == "event":
                rec.write_event(x)
            else:
                rec.write_params(*x)
    return rec


def _write_direct(path: Path, items: list[tuple[str, Any]], **kw: Any) -> None:
    """The oracle: the same items fed to a LogSink in this process, in order."""
    sink = LogSink(LogSpec.build(path, CFG, {"operator": "alice"}, **kw))
    for kind, x in items:
        sink.write(x if kind != "params" else (x[0], dict(x[1])))
    sink.finish()


def _untimed(msg: Any) -> Any:
    """A decoded message without its timestamps (UTC times differ between two logs)."""
    if isinstance(msg, dict):
        return {k: _untimed(v) for k, v in msg.items() if k != "timestamp"}
    if isinstance(msg, list):
        return [_untimed(v) for v in msg]
    return msg


def _messages(path: Path) -> list[tuple[str, int, int, int, str]]:
    """(topic, log and publish time from t0_utc_ns [ns], sequence, message without its
    timestamps as text: NaN compares equal)."""
    t0 = read_log(path).t0_utc_ns
    with open(path, "rb") as f:
        return [
            (
                c.topic,
                m.log_time - t0,
                m.publish_time - t0,
                m.sequence,
                repr(
                    _untimed(proto.to_dict(proto.message_class(s.name, s.data).FromString(m.data)))
                ),
            )
            for s, c, m in make_reader(f).iter_messages()
        ]


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    meta = read_log(path).metadata
    meta["mgemu.session"].pop("start_time_utc")
    meta["mgemu.time"].pop("t0_utc_ns")
    return meta


def _shifted(kind: str, x: Any, dt_s: float) -> Any:
    """The item with its time moved by dt_s [s]."""
    if kind == "params":
        return (x[0] + dt_s, x[1])
    return dataclasses.replace(x, t_s=x.t_s + dt_s)


CASES = {
    "every layout": ({}, 0.0),
    "decimated /tf": ({"decimate": {"/tf": 7}, "compression": "lz4"}, 0.0),
    "negative times, auto t0": ({}, -0.7),
}


@pytest.mark.parametrize("case", list(CASES))
def test_log_is_message_for_message_the_sinks(tmp_path: Path, case: str) -> None:
    """The same inputs give the same messages (topic, times, sequence, contents), in
    the same order, and the same metadata as a LogSink fed directly in this process."""
    kw, shift = CASES[case]
    items = [(k, _shifted(k, x, shift)) for k, x in _inputs()]
    _write_direct(tmp_path / "direct.mcap", items, **kw)
    rec = _write(ProcessRecorder, tmp_path / "proc.mcap", items, **kw)
    assert (rec.queued, rec.written, rec.dropped, rec.pending) == (len(items), len(items), 0, 0)
    want = _messages(tmp_path / "direct.mcap")
    assert len(want) > 5 * N and _messages(tmp_path / "proc.mcap") == want
    assert _metadata(tmp_path / "proc.mcap") == _metadata(tmp_path / "direct.mcap")
    assert rec.messages == len(want)


def test_cycles_events_and_params_read_back_identical(tmp_path: Path) -> None:
    """Cycles (with and without truth/reference; quantities at the log's float32 precision),
    events and parameters read back equal."""
    recs = synth.cycles(N)
    items = [("event", e) for e in synth.events()] + [("params", p) for p in synth.params()]
    _write(ProcessRecorder, tmp_path / "p.mcap", items + [("cycle", r) for r in recs])
    log = read_log(tmp_path / "p.mcap")
    c = log.cycles()
    np.testing.assert_array_equal(c.t_s, [r.t_s for r in recs])
    for name in ("wrench_raw_S", "q_arm_rad", "twist_cmd_W", "quat_W_tip", "q_arm_true_rad"):
        np.testing.assert_array_equal(
            getattr(c, name), synth.logged([getattr(r, name) for r in recs])
        )
    assert c.safety_reason.tolist() == [r.safety_reason for r in recs]
    for which in ("truth", "reference"):
        has = [getattr(r, which) is not None for r in recs]
        got = getattr(c, which).foot_force_W[has]
        want = np.stack(
            [getattr(r, which).foot_force_W for r, h in zip(recs, has, strict=True) if h]
        )
        np.testing.assert_array_equal(got, synth.logged(want))
        assert np.isnan(getattr(c, which).p_B_W[~np.asarray(has)]).all()
    assert log.events == synth.events() and log.params == synth.params()
    assert log.config == Config() and log.session["operator"] == "alice"


def test_ring_wraps_around_many_times(tmp_path: Path) -> None:
    """With a ring of ~40 cycles, 1500 cycles go round it many times and all read back."""
    recs = synth.cycles(1500)
    rec = _write(ProcessRecorder, tmp_path / "w.mcap", [("cycle", r) for r in recs],
                 ring_bytes=64 * 1024)  # fmt: skip
    assert rec.ring_laps >= 10 and rec.written == len(recs)
    c = read_log(tmp_path / "w.mcap").cycles()
    np.testing.assert_array_equal(c.dx, synth.logged([r.dx for r in recs]))
    np.testing.assert_array_equal(
        c.truth.com_W[::3], synth.logged([r.truth.com_W for r in recs[::3]])
    )


def test_paused_child_fills_the_backlog_and_loses_nothing(tmp_path: Path) -> None:
    """While the child is stopped, cycles beyond the ring wait in the backlog (counted);
    once it resumes, flush_wait() writes every one of them in order."""
    recs = synth.cycles(300)
    rec = ProcessRecorder(tmp_path / "b.mcap", CFG, ring_bytes=64 * 1024)
    os.kill(rec._proc.pid, signal.SIGSTOP)
    try:
        for r in recs:
            rec.write_cycle(r)
        assert rec.queued == 300 and rec.written == 0 and rec.pending == 300
        assert 200 < rec.backlog == rec.backlog_peak < 300
        assert not rec.flush_wait(timeout=0.01)
    finally:
        os.kill(rec._proc.pid, signal.SIGCONT)
    assert rec.flush_wait(timeout=120)
    assert (rec.backlog, rec.written, rec.pending, rec.dropped) == (0, 300, 0, 0)
    rec.close()
    c = read_log(tmp_path / "b.mcap").cycles()
    np.testing.assert_array_equal(
        c.wrench_comp_B_W, synth.logged([r.wrench_comp_B_W for r in recs])
    )


def test_child_error_is_raised_on_close_and_prior_data_kept(tmp_path: Path) -> None:
    """A record the child cannot write (t_s < 0) fails the log: close() raises
    RecordingError, later records are dropped, the file is complete up to the failure."""
    recs = synth.cycles(30)
    rec = ProcessRecorder(tmp_path / "err.mcap", CFG)
    for r in [*recs[:20], dataclasses.replace(recs[20], t_s=-1.0), *recs[21:]]:
        rec.write_cycle(r)
    assert not rec.flush_wait(timeout=120)
    with pytest.raises(RecordingError, match="sample time"):
        rec.close()
    assert rec.written == 20 and rec.dropped == 10 and isinstance(rec.error, RecordingError)
    log = read_log(tmp_path / "err.mcap")
    assert not log.truncated
    np.testing.assert_array_equal(log.cycles().dx, synth.logged([r.dx for r in recs[:20]]))


def test_killed_child_makes_close_raise_and_the_file_keeps_a_prefix(tmp_path: Path) -> None:
    """After the child is killed, close() returns (RecordingError, records counted as
    dropped) and the file reads back an exact prefix of the cycles written before."""
    recs = synth.cycles(3 * CHUNK_SIZE // 4000 + 50)
    first = len(recs) - 50
    rec = ProcessRecorder(tmp_path / "k.mcap", CFG)
    for r in recs[:first]:
        rec.write_cycle(r)
    assert rec.flush_wait(timeout=120)
    rec._proc.kill()
    rec._proc.join()
    for r in recs[first:]:
        rec.write_cycle(r)
    with pytest.raises(RecordingError, match="died"):
        rec.close(timeout=5.0)
    assert rec.written == first and rec.dropped == 50 and rec.pending == 0
    with pytest.raises(RecordingError, match="closed"):
        rec.write_cycle(recs[0])
    log = read_log(tmp_path / "k.mcap")
    k = len(log.cycles())
    assert log.truncated and 0 < k <= first
    np.testing.assert_array_equal(log.cycles().t_s, [r.t_s for r in recs[:k]])


def test_bad_arguments_fail_at_construction(tmp_path: Path) -> None:
    """A bad decimate, compression or path raises RecordingError before any child starts."""
    with pytest.raises(RecordingError, match="decimate"):
        ProcessRecorder(tmp_path / "x.mcap", CFG, decimate={"/controller/state": 2})
    with pytest.raises(RecordingError, match="compression"):
        ProcessRecorder(tmp_path / "x.mcap", CFG, compression="gzip")
    with pytest.raises(RecordingError, match="cannot create"):
        ProcessRecorder(tmp_path / "no" / "such" / "dir.mcap", CFG)


def _in_daemon(path: str, orphan_path: str, out: Any) -> None:
    """Run in a daemonic process: one closed log, then one left open when it dies."""
    recs = synth.cycles(40)
    with ProcessRecorder(path, CFG) as rec:
        for r in recs[:20]:
            rec.write_cycle(r)
    rec = ProcessRecorder(orphan_path, CFG)
    for r in recs[:30]:
        rec.write_cycle(r)
    out.put(rec.flush_wait(timeout=120))
    out.close()
    out.join_thread()  # the message must leave before os._exit
    for r in recs[30:]:
        rec.write_cycle(r)
    os._exit(0)  # no close(), no atexit: the recorder child must finish the file


def test_works_in_a_daemonic_process_and_outlives_its_parent(tmp_path: Path) -> None:
    """A daemonic process (like the engine process) can record; when it dies without
    closing, the child writes what is in the ring and finalizes the file."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    proc = ctx.Process(target=_in_daemon, args=(str(a), str(b), out), daemon=True)
    proc.start()
    assert out.get(timeout=120) is True
    proc.join(timeout=120)
    assert len(read_log(a).cycles()) == 20
    wait_until(  # the orphaned child notices within its idle wait
        lambda: b.stat().st_size and not read_log(b).truncated,
        120.0,
        "the orphaned child to finalize the file",
        poll_s=0.1,
    )
    log = read_log(b)
    assert not log.truncated
    np.testing.assert_array_equal(log.cycles().t_s, [r.t_s for r in synth.cycles(40)])


def test_row_layout_round_trips_a_record() -> None:
    """A record packed into a ring entry and rebuilt has every field bit-identical."""
    rec = synth.cycles(1, seed=5)[0]
    key, arrays = rg.gather(rec)
    lay = rg.layout_of(key)
    entry = np.empty(lay.length)
    rg.Packer(0, lay).fill(entry, (7, rec.t_s, 0, 1), arrays, rec)
    back = rg.rebuild(entry, lay, {0: rec.safety_state, 1: rec.safety_reason})
    assert entry[:2].tolist() == [7, 0]
    for f in dataclasses.fields(CycleRecord):
        a, b = getattr(back, f.name), getattr(rec, f.name)
        if f.name in ("truth", "reference"):
            assert (a is None) == (b is None)
            for g in dataclasses.fields(a) if a is not None else ():
                np.testing.assert_array_equal(getattr(a, g.name), getattr(b, g.name))
        elif isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b


def test_max_lag_keeps_a_free_running_producer_within_reach_of_the_file(
    tmp_path: Path,
) -> None:
    """With max_lag_s set, write_cycle waits while the child is that far behind: with the
    child stopped the producer holds at the limit, and no accepted cycle is ever more than
    max_lag_s ahead of the file; resumed, every cycle is written."""
    import threading

    recs = synth.cycles(600)
    rec = ProcessRecorder(tmp_path / "lag.mcap", CFG, max_lag_s=0.05)
    os.kill(rec._proc.pid, signal.SIGSTOP)
    lags: list[float] = []

    def produce() -> None:
        for r in recs:
            rec.write_cycle(r)
            lags.append(rec.lag_s)

    th = threading.Thread(target=produce)
    try:
        th.start()
        wait_until(lambda: rec.queued >= 51, what="51 queued cycles (t = 0 .. 0.05 s)")
        assert rec.queued == 51 and th.is_alive()
    finally:
        os.kill(rec._proc.pid, signal.SIGCONT)
    th.join(timeout=120)
    assert not th.is_alive()
    rec.close()
    assert max(lags) <= 0.05 + 1e-9 and rec.written == len(recs)
    assert len(read_log(tmp_path / "lag.mcap").cycles()) == len(recs)


def test_finish_reports_instead_of_raising(tmp_path: Path) -> None:
    """finish() of a clean log says complete; of a log whose child failed it says
    incomplete with the reason and the counts, without raising."""
    recs = synth.cycles(10)
    with ProcessRecorder(tmp_path / "ok.mcap", CFG) as ok:
        for r in recs:
            ok.write_cycle(r)
        status = ok.finish()
    assert to_builtins(status) == {
        "path": str(tmp_path / "ok.mcap"),
        "complete": True,
        "reason": None,
        "records_written": 10,
        "records_dropped": 0,
    }
    bad = ProcessRecorder(tmp_path / "bad.mcap", CFG)
    for r in [*recs[:5], dataclasses.replace(recs[5], t_s=-1.0), *recs[6:]]:
        bad.write_cycle(r)
    status = bad.finish()
    assert not status.complete and "sample time" in (status.reason or "")
    assert (status.records_written, status.records_dropped) == (5, 5)


_MAIN_SCRIPT = """
import sys
from pathlib import Path

if __name__ == "__mp_main__":  # imported by a spawned child
    Path(sys.argv[1]).joinpath("child-imported-main").touch()

if __name__ == "__main__":
    from app.config import Config, to_yaml
    from app.recording import ProcessRecorder

    main = sys.modules["__main__"]
    rec = ProcessRecorder(Path(sys.argv[1]) / "m.mcap", to_yaml(Config()))
    assert sys.modules["__main__"] is main, "the main module was not put back"
    rec.close()
    assert rec.written == 0
"""


def test_the_recorder_child_starts_without_the_parents_main_script(tmp_path: Path) -> None:
    """A spawned recorder child does not import the parent's main script (whose imports,
    a benchmark's or a program's, delayed the log's start by 1-2 s), and the parent's
    main module is back in place once it started."""
    import subprocess
    import sys

    script = tmp_path / "main_script.py"
    script.write_text(_MAIN_SCRIPT)
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "m.mcap").stat().st_size > 0
    assert not (tmp_path / "child-imported-main").exists()


def test_the_recorder_childs_imports_leave_out_the_config_and_the_reader() -> None:
    """What the recorder child imports (its entry point, and the writing modules its
    arguments unpickle into) needs neither the config models (pydantic) nor the log
    reader: the package's names are imported on first use, and still resolve."""
    import subprocess
    import sys

    import app.recording

    code = (
        "import sys, app.recording.process_child, app.recording.sink\n"
        "print(sorted(m for m in ('pydantic', 'app.config', 'app.recording.reader', "
        "'app.recording.export', 'mujoco') if m in sys.modules))"
    )
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
    for name in app.recording.__all__:
        assert getattr(app.recording, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        app.recording.nope  # noqa: B018
