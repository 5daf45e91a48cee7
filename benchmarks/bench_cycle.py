"""Control-cycle cost by part, against a bare MuJoCo step of the same testbed model.

Run from the repository root:

    python benchmarks/bench_cycle.py [--cycles 3000]

Prints CPU µs per call of each part of one 1 kHz cycle (plant, ground truth, the controller's
stages: input wrench, admittance input with the passivity observer and the force predictor
(and the predictor alone), admittance step, tracking and IK; safety, recording), the whole
cycle with and without the reference world,
and their ratios to one bare ``mj_step`` measured in the same run. Its last lines are the
figures of issue 12, each a ratio or a rate measured in this run:

- ``cycle_ratio``: one whole cycle (``Session.step``, testbed only: no reference world,
  no log, no history) / the ``physics_substeps`` bare ``mj_step`` calls it contains;
- ``cycle_ratio_full``: the same with the reference world and the MCAP log;
- ``log_bytes_per_s``: bytes on disk per simulated second of a log of every cycle at the
  full rate (recorded cycles of a landing replayed into the recorder's public API);
- ``recorder_cpu_us_per_cycle``: CPU of this process and of the recorder process from
  the first of those cycles until the recorder has written the last, per cycle (the
  recorder's start-up and end, per log, left out);
- ``headless_rtf``: simulated s / wall s of the run loop of ``mgemu run astro_landing``
  (with its log), first cycle to last;
- ``headless_rtf_cpu``: the same run's simulated s / CPU s of the whole run (model build,
  loop, recorder process): what a loaded machine cannot distort;
- ``rollout_landings_per_s``: 3 s reference-world landings per wall second, batched
  through :func:`app.sim.rollout.roll_landings` on two MuJoCo threads (median of three
  runs, alternating with three in the world's 0.5 ms steps throughout, whose ratio the
  line before prints).
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from app import config
from app.control.virtual_body import ArmMeasurement
from app.control.wrench import contact_wrench_B_W
from app.engine.session import Session
from app.experiments.runner import run_experiment
from app.recording import ProcessRecorder
from app.sim.landing_world import LandingCase, LandingWorld
from app.sim.rollout import roll_landings
from app.types.telemetry import CycleRecord

ROLLOUT_CASES = 16
ROLLOUT_WINDOW_S = 3.0
"""Reference-world landings of the rollout figure, and the time each may take [s]."""
CLOSE_S = 120.0
"""How long a recorder child may make no progress before close() gives up [s]: on a
heavily loaded machine a niced child can starve for longer than the default 10 s."""


def per_call_us(fn: Callable[[], object], n: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean CPU time of ``fn`` over ``n`` calls [µs] (CPU time of this
    process: on a loaded machine wall time measures the other jobs; the ratios below compare
    CPU with CPU, so they hold under load)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time() - t0) / n)
    return best * 1e6


def emulating_session(
    cfg: config.Config, recorder: ProcessRecorder | None, keep_history: bool = True
) -> Session:
    """A session stepped past settling and launch, in free flight."""
    s = Session(cfg, recorder=recorder, keep_history=keep_history)
    s.start()
    while s.t_s < 0.05:
        s.step()
    return s


def _cpu_s() -> float:
    """CPU time of this process and of its children that have ended [s]."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


def landing_records(cfg: config.Config, n: int) -> list[CycleRecord]:
    """n consecutive cycle records of a landing (free flight, contact, rebound), with the
    ground truth a logged session records."""
    s = Session(cfg, keep_history=False, truth_every_cycle=True)
    s.start()
    while s.t_s < 0.5:  # into the approach: the touch-down follows within n cycles
        s.step()
    recs = [s.step() for _ in range(n)]
    s.rig.close()
    return recs


def recorder_cost(cfg: config.Config, recs: list[CycleRecord], tmp: Path) -> tuple[float, float]:
    """(log bytes per simulated second, recorder CPU per cycle [µs]) of writing recs.

    CPU of this process and of the recorder process from the first write_cycle until the
    recorder has written every cycle (``flush_wait``), the recorder's read from /proc
    (NaN where there is none). Its start-up (imports, file header) and its end (summary,
    footer, interpreter exit), 0.6-0.8 s and 0.2-0.35 s of CPU that vary by 0.1-0.2 s
    from one process to the next (30-60 µs per cycle of 3000, more than the figure), are
    per log, not per cycle, and left out. The bytes are those beyond an empty log's.
    """
    meta = {"experiment": cfg.experiment.name}
    cpu_s, size = [], []
    for k, records in enumerate(([], recs)):
        path = tmp / f"log{k}.mcap"
        rec = ProcessRecorder(path, config.to_yaml(cfg), meta, t0_s=-10.0)
        deadline = time.monotonic() + CLOSE_S
        while not rec.ready and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.05)  # the child's first idle poll
        child0_s, c0 = rec.cpu_s, time.process_time()
        for r in records:
            rec.write_cycle(r)
        assert rec.flush_wait(CLOSE_S), "the recorder did not write every cycle"
        cpu_s.append(time.process_time() - c0 + rec.cpu_s - child0_s)
        state = rec.finish(timeout=CLOSE_S)
        assert state.complete, state.reason
        size.append(os.path.getsize(path))
    span_s = recs[-1].t_s - recs[0].t_s + cfg.loop.dt
    return (size[1] - size[0]) / span_s, 1e6 * (cpu_s[1] - cpu_s[0]) / len(recs)


def headless_rtf(tmp: Path) -> tuple[float, float]:
    """(simulated s / wall s of the run loop, simulated s / CPU s of the whole run with its
    recorder process) of ``mgemu run astro_landing`` (with its log)."""
    cfg = config.load("astro_landing", values={"loop.pacing": "free"})
    c0 = _cpu_s()
    result = run_experiment(cfg, tmp / "run.mcap")
    cpu_s = _cpu_s() - c0
    return result.simulated_s / result.loop_wall_s, result.simulated_s / cpu_s


class RolloutRate(NamedTuple):
    """Batched reference-world landings, in both step modes (three runs each, in turn)."""

    per_s: float
    """Landings per wall second, median (flights in 1 ms steps, the default)."""
    sim_s: float
    """Mean simulated time per landing [s]."""
    ratio: float
    """per_s / the same median in the world's 0.5 ms steps throughout."""
    steps: float
    steps_world: float
    """Mean physics steps per landing, in the two modes (deterministic)."""


def rollout_rate() -> RolloutRate:
    """The rollout figure: ROLLOUT_CASES landings batched on two MuJoCo threads."""
    cfg = config.load("astro_landing")
    world = LandingWorld(cfg)
    g = cfg.controller.gravity.g_m_s2
    rng = np.random.default_rng(0)
    cases = [
        LandingCase(float(v), 0.0, 0.0, float(p), 0.0, 0.0, 0.6, g)
        for v, p in zip(
            rng.uniform(0.05, 0.25, ROLLOUT_CASES),
            rng.uniform(0.0, 15.0, ROLLOUT_CASES),
            strict=True,
        )
    ]
    roll_landings(world, cases[:2], threads=2, window_s=0.1)  # warm up (thread pool, caches)
    rates: dict[bool, list[float]] = {True: [], False: []}
    outs = {}
    for _ in range(3):
        for coarse in (True, False):
            w0 = time.perf_counter()
            outs[coarse] = roll_landings(
                world, cases, threads=2, window_s=ROLLOUT_WINDOW_S, coarse_steps=coarse
            )
            rates[coarse].append(len(cases) / (time.perf_counter() - w0))
    fast, exact = float(np.median(rates[True])), float(np.median(rates[False]))
    return RolloutRate(
        per_s=fast,
        sim_s=float(outs[True].t_rolled_s.mean()),
        ratio=fast / exact,
        steps=float(outs[True].case_steps.mean()),
        steps_world=float(outs[False].case_steps.mean()),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=3000)
    n = ap.parse_args().cycles
    cfg = config.load("astro_landing", ["loop.pacing=free"])
    s = emulating_session(cfg, None)
    rig, ctl = s.rig, s.controller
    model, data = rig.model, rig.data  # type: ignore[attr-defined]

    # Bare MuJoCo step of the same model, from a copy of the current state.
    data_copy = mujoco.MjData(model)
    mujoco.mj_copyData(data_copy, model, data)
    bare = per_call_us(lambda: mujoco.mj_step(model, data_copy), n)

    arm = rig.arm.read()
    ws = rig.sensor.read()
    assert ws is not None
    q, raw = arm.q_rad, ws.wrench_S
    poses = ctl.poses(q)
    frames = ctl.kin.chain(q)
    twist = np.array([0.0, 0.0, -0.13, 0.0, 0.0, 0.0])
    virtual = ctl.virtual.state
    measured = ArmMeasurement(frames, poses, arm.qd_rad_s)

    parts: dict[str, float] = {}
    parts["plant: rig.advance (substeps + sensor model)"] = per_call_us(
        lambda: rig.advance(cfg.loop.dt), n
    )
    parts["plant: ground truth for the log"] = per_call_us(rig.truth, n)
    parts["ref. maths: forward kinematics + mount poses"] = per_call_us(
        lambda: ctl.mount.poses(ctl.kin.chain(q).T_W_F), n
    )
    parts["ref. maths: stage 1, input wrench"] = per_call_us(
        lambda: contact_wrench_B_W(raw, poses.T_W_S, poses.T_W_B, ctl.payload), n
    )
    wrench = np.zeros(6)
    parts["stage 2, admittance input (compiled kernels, Python glue)"] = per_call_us(
        lambda: ctl.virtual.inputs.wrench(wrench, virtual, ctl.admittance.energy(), measured),
        n,
    )
    predictor = ctl.virtual.inputs.predictor
    if predictor is not None:  # astro_landing's delay compensation
        p_B, v_B = poses.T_W_B.p, np.zeros(3)
        parts["stage 2,   of which force predictor (compiled)"] = per_call_us(
            lambda: predictor.step(wrench, v_B, p_B, p_B, v_B), n
        )
    parts["stage 2, admittance step (compiled)"] = per_call_us(
        lambda: ctl.admittance.step(wrench), n
    )
    parts["ref. maths: stage 3, tracking + IK"] = per_call_us(
        lambda: ctl.tracker.track(q, frames, virtual, poses.T_W_B), n
    )
    parts["ref. maths:   of which IK solve"] = per_call_us(
        lambda: ctl.ik.solve(q, twist, ctl.mount.T_F_B.p, ctl.dt, frames), n
    )
    from app.control.emulation import EmulationController
    from app.control.safety import SafetyInputs
    from app.types.rig import WrenchSample

    def update_us(compiled: bool) -> float:
        """One controller update (emulating, fresh samples) [µs]."""
        c = EmulationController(cfg, compiled=compiled)
        c.safety.arm(0.0)
        c.safety.start(0.0)
        c.hold(q)
        c.prescribe(twist)
        c.emulate()
        seq = iter(range(10**9))
        health = rig.health()
        return per_call_us(lambda: c.update(arm, WrenchSample(0.0, raw, next(seq)), health, 0.0), n)

    parts["controller update, compiled"] = update_us(True)
    parts["controller update, Python reference"] = update_us(False)

    inputs = SafetyInputs(raw, 0, 0.0, 0, 0, q, poses.T_W_F.p, 0.13, np.zeros(7), True)
    parts["safety check + gate"] = per_call_us(
        lambda: ctl.safety.gate(np.zeros(7)) if ctl.safety.check(0.0, inputs) else None, n
    )

    with tempfile.TemporaryDirectory() as tmp:
        rec_path = Path(tmp) / "bench.mcap"
        recorder = ProcessRecorder(rec_path, config.to_yaml(cfg), {}, t0_s=-10.0)
        s_rec = emulating_session(cfg, recorder)
        last = s_rec.step()
        parts["recording: write_cycle (enqueue)"] = per_call_us(
            lambda: recorder.write_cycle(last), n
        )
        recorder.close(timeout=CLOSE_S)
        s_rec.rig.close()
        recorder = ProcessRecorder(rec_path, config.to_yaml(cfg), {}, t0_s=-10.0)
        s_rec = emulating_session(cfg, recorder, keep_history=False)
        whole_ref = per_call_us(s_rec.step, n // 3, repeats=3)
        recorder.close(timeout=CLOSE_S)
        s_rec.rig.close()
        log_rate, rec_cpu = recorder_cost(cfg, landing_records(cfg, n), Path(tmp))
        rtf, rtf_cpu = headless_rtf(Path(tmp))

    cfg_noref = config.load("astro_landing", ["loop.pacing=free", "experiment.reference=false"])
    s_noref = emulating_session(cfg_noref, None, keep_history=False)
    whole = per_call_us(s_noref.step, n // 3, repeats=3)
    landings = rollout_rate()

    print(f"bare mj_step of the testbed model: {bare:8.1f} µs   (baseline)")
    for name, us in parts.items():
        print(f"  {name:48s} {us:8.1f} µs   {us / bare:5.2f} x bare step")
    print(
        f"whole cycle, testbed only (no reference, no log):  {whole:8.1f} µs   "
        f"{whole / bare:5.2f} x bare step"
    )
    print(
        f"whole cycle with reference world + MCAP log:       {whole_ref:8.1f} µs   "
        f"{whole_ref / bare:5.2f} x bare step"
    )
    substeps = cfg.loop.physics_substeps
    print(
        f"(one control cycle = {substeps} physics steps; vs {substeps} bare steps: "
        f"{whole / (substeps * bare):.2f} x)"
    )
    print(
        f"batched landings: {ROLLOUT_CASES} cases, {landings.sim_s:.2f} s simulated each on "
        f"average (window {ROLLOUT_WINDOW_S:g} s), load average {os.getloadavg()[0]:.2f}; "
        f"{landings.steps:.0f} physics steps each ({landings.steps_world:.0f} in the world's "
        f"0.5 ms steps throughout), {landings.ratio:.2f} x that mode's rate (this run)"
    )
    print(f"cycle_ratio={whole / (substeps * bare):.2f}")
    print(f"cycle_ratio_full={whole_ref / (substeps * bare):.2f}")
    print(f"log_bytes_per_s={log_rate:.0f}")
    print(f"recorder_cpu_us_per_cycle={rec_cpu:.1f}")
    print(f"headless_rtf={rtf:.2f}")
    print(f"headless_rtf_cpu={rtf_cpu:.2f}")
    print(f"rollout_landings_per_s={landings.per_s:.1f}")


if __name__ == "__main__":
    main()
