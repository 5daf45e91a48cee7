r"""Headless experiment runs: as fast as the machine allows, with an MCAP log and a
summary of the emulated run beside the true-microgravity reference run.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from app.analysis.impacts import summarize_impact
from app.analysis.predictions import surface_normal_W
from app.config import Config, to_yaml
from app.control.schedule import Schedule
from app.engine.loop import RateLoop
from app.engine.session import History, Session
from app.errors import EmulatorError
from app.model.emulated import EmulatedBody, emulated_com_velocity
from app.types.results import (
    DampedResponse,
    Fidelity,
    LogState,
    PulseResponse,
    RunSummary,
    SafetyFault,
    SafetyReport,
    WorldMetrics,
)
from app.types.rig import Rig
from app.types.telemetry import BodyTruth, Event

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunResult:
    summary: RunSummary
    """The metrics, emulation beside reference (SI units)."""
    log_path: Path | None
    history: History
    events: tuple[Event, ...] = ()
    """The session's events (safety transitions with their reasons among them)."""
    simulated_s: float = math.nan
    """Sample time the run loop covered, first cycle to last [s]."""
    loop_wall_s: float = math.nan
    """Wall time of the run loop, first cycle to last [s] (benchmarks/bench_cycle.py)."""


@dataclass(frozen=True)
class _Track:
    """One world's truth over a run as arrays (what the metrics and fidelity read)."""

    p_B_W: np.ndarray
    """(n, 3) [m]"""
    twist_B_W: np.ndarray
    """(n, 6) [m/s, rad/s]"""
    foot_force_W: np.ndarray
    """(n, n_feet, 3) [N]"""
    vcom_W: np.ndarray
    """(n, 3) velocity of the whole emulated body's centre of mass [m/s]."""


def _track(truths: list[BodyTruth], body: EmulatedBody) -> _Track:
    twist = np.stack([b.twist_B_W for b in truths])
    return _Track(
        p_B_W=np.stack([b.p_B_W for b in truths]),
        twist_B_W=twist,
        foot_force_W=np.stack([b.foot_force_W for b in truths]),
        vcom_W=emulated_com_velocity(body, np.stack([b.vcom_W for b in truths]), twist[:, :3]),
    )


def _until(
    t: np.ndarray, truths: list[BodyTruth], t_end_s: float | None
) -> tuple[np.ndarray, list[BodyTruth]]:
    """The samples of one world (tail-aligned with t) up to t_end_s (all when None)."""
    n = min(len(t), len(truths))
    t, truths = t[len(t) - n :], truths[len(truths) - n :]
    if t_end_s is None:
        return t, truths
    k = int(np.searchsorted(t, t_end_s, side="right"))
    return t[:k], truths[:k]


def _metrics(
    t: np.ndarray, truths: list[BodyTruth], normal: np.ndarray, body: EmulatedBody, cfg: Config
) -> WorldMetrics:
    """Impact metrics on the velocity of the whole emulated body's centre of mass, and its
    first impact beyond the normal axis (spin, energy, slip)."""
    from app.analysis.beyond_normal import beyond_normal
    from app.analysis.impacts import detect_contacts
    from app.maths.rotations import quat_to_matrix

    n = min(len(t), len(truths))
    if n < 2:
        return WorldMetrics.not_run()
    t, tr = t[-n:], _track(truths[-n:], body)
    m = summarize_impact(t, tr.foot_force_W, tr.vcom_W, normal, body.mass_kg)
    if m is None:
        return WorldMetrics.no_contact()
    events = detect_contacts(t, tr.foot_force_W)
    R_W_B = quat_to_matrix(truths[-n:][max(events[0].i_start - 1, 0)].quat_W_B)
    I_W = R_W_B @ _inertia_com_B(cfg, body) @ R_W_B.T
    extra = beyond_normal(
        t, tr.foot_force_W, tr.vcom_W, tr.twist_B_W[:, 3:], events, normal, body.mass_kg,
        I_W, float(cfg.surface.friction),
    )  # fmt: skip
    return WorldMetrics.of_impact(m, extra)


def _inertia_com_B(cfg: Config, body: EmulatedBody) -> np.ndarray:
    """(3, 3) inertia of the emulated body about its CoM, axes of B [kg m^2]."""
    from app.analysis.beyond_normal import body_inertia_com_B
    from app.model.astro import payload_properties

    p = payload_properties(cfg.robot)
    return body_inertia_com_B(
        p.mass_kg, p.com_B, p.inertia_com, body.extra_mass_kg, body.extra_inertia_diag
    )


def _response(t: np.ndarray, truths: list[BodyTruth], axis: int, t_free: float) -> DampedResponse:
    """Damping ratio and period of the free response along one translational axis."""
    from app.analysis.response import damped_response_metrics

    if not truths or len(truths) != len(t):
        return DampedResponse(None, None)
    x = np.array([b.p_B_W[axis] for b in truths])
    keep = t >= t_free
    try:
        zeta, period = damped_response_metrics(t[keep], x[keep])
    except EmulatorError:
        return DampedResponse(None, None)
    return DampedResponse(zeta, period)


def _pulse_responses(
    session: Session, t: np.ndarray, truths: list[BodyTruth]
) -> PulseResponse | None:
    from app.analysis.response import closed_form_metrics, window_needed_s

    pulse = session.cfg.experiment.pulse
    if pulse is None:
        return None
    axis = int(np.argmax(np.abs(pulse.wrench_W[:3])))
    c = session.controller.params
    m, K, C = session.body.mass_kg, float(c.K[axis]), float(c.C[axis])
    zeta, period = closed_form_metrics(m, K, C)
    t_free = pulse.start_s + pulse.duration_s
    return PulseResponse(
        axis="xyz"[axis],
        closed_form=DampedResponse(zeta, period),
        emulation=_response(t, truths, axis, t_free),
        window_s=float(t[-1] - t_free) if len(t) else 0.0,
        window_needed_s=window_needed_s(m, K, C),
    )


def _fidelity(
    t: np.ndarray, h: History, normal: np.ndarray, eb: EmulatedBody, t_end_s: float | None
) -> Fidelity | None:
    """app.analysis.fidelity of the emulated body against the reference (tail-aligned),
    up to t_end_s (the first fault) when given."""
    from app.analysis.fidelity import fidelity

    n = min(len(t), len(h.truth), len(h.reference))
    if n < 2:
        return None
    t, emu_truth = _until(t[-n:], h.truth[-n:], t_end_s)
    ref_truth = h.reference[-n:][: len(t)]
    if len(t) < 2:
        return None
    return fidelity(t, _track(emu_truth, eb), _track(ref_truth, eb), normal, eb.mass_kg)


def _with_beyond(f: Fidelity | None, emu: WorldMetrics, ref: WorldMetrics) -> Fidelity | None:
    """The fidelity with the spin and energy-restitution errors of the first impact."""
    from app.analysis.beyond_normal import spin_error_pct

    a, b = emu.beyond_normal, ref.beyond_normal
    if f is None or a is None or b is None:
        return f
    return msgspec.structs.replace(
        f,
        omega_after_error_pct=spin_error_pct(a.omega_after_rad_s, b.omega_after_rad_s),
        energy_restitution_error=a.energy_restitution - b.energy_restitution,
    )


def safety_report(session: Session) -> SafetyReport:
    """The supervisor's final state and every fault (from the session's safety events)."""
    faults = tuple(
        SafetyFault(round(float(ev.t_s), 9), str(ev.data.get("reason", ev.message)))
        for ev in session.events
        if ev.kind == "safety" and ev.data.get("to") == "FAULT"
    )
    return SafetyReport(final_state=session.controller.safety.state.name, faults=faults)


def summarize(session: Session) -> RunSummary:
    """The run's metrics, emulation beside reference; the emulation's stop at the first
    safety fault (after it the braked robot rests on the table: no metric of the run)."""
    from app.analysis.validity import invalid_reasons

    h = session.history
    t = np.asarray(h.t_s)
    normal = surface_normal_W(session.cfg.surface.tilt_deg)
    safety = safety_report(session)
    t_fault = safety.first_fault_s
    emulation = _metrics(*_until(t, h.truth, t_fault), normal, session.body, session.cfg)
    reference = _metrics(t, h.reference, normal, session.body, session.cfg)
    response = _pulse_responses(session, *_until(t, h.truth, t_fault))
    invalid = invalid_reasons(safety, emulation, reference, response)
    return RunSummary(
        experiment=session.cfg.experiment.name,
        emulation=emulation,
        reference=reference,
        emulated_mass_kg=float(session.body.mass_kg),
        fidelity=_with_beyond(_fidelity(t, h, normal, session.body, t_fault), emulation, reference),
        safety=safety,
        valid=not invalid,
        invalid=invalid,
        response=response,
    )


def run_experiment(
    cfg: Config,
    out: Path | None = None,
    progress: Callable[[float], None] | None = None,
    rig: Rig | None = None,
) -> RunResult:
    """Run the configured experiment free-running; log to ``out`` (MCAP) if given.

    rig: the rig to run on (default: the one the config names)."""
    recorder = None if out is None else _open_log(cfg, out)
    log_state = None
    session = Session(cfg, rig=rig, recorder=recorder, reference_ahead=True)
    total = session.schedule.duration_s - session.schedule.t_begin
    try:
        session.start()
        # Hardware runs in real time; a simulation runs as fast as it can.
        loop = None if session.rig.simulated else RateLoop(cfg.loop.dt)
        i = 0
        t_first = session.t_s
        wall0 = time.perf_counter()
        while not session.done:
            session.step()
            if loop is not None:
                loop.wait()
            i += 1
            if progress is not None and i % 100 == 0:
                progress(min((session.t_s - session.schedule.t_begin) / total, 1.0))
        loop_wall_s = time.perf_counter() - wall0
        simulated_s = session.t_s - t_first
        session.finish()
    finally:
        session.close_reference_ahead()
        session.rig.close()
        if recorder is not None:
            log_state = recorder.finish()  # never raises: the summary says what happened
    if progress is not None:
        progress(1.0)
    return RunResult(
        _with_log(summarize(session), log_state),
        out,
        session.history,
        tuple(session.events),
        simulated_s,
        loop_wall_s,
    )


MAX_LOG_LAG_S = 0.5
"""A simulated run waits for its recorder when it is this far behind [s] (sample time)."""


def _open_log(cfg: Config, out: Path) -> Any:
    """The run's recorder; a free-running (simulated) run waits for it, a paced one not."""
    from app.recording.process_writer import ProcessRecorder

    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"experiment": cfg.experiment.name, "rig": cfg.rig}
    t0_s = Schedule.from_config(cfg).t_begin
    lag = None if cfg.rig in ("hardware", "fake-hardware") else MAX_LOG_LAG_S
    return ProcessRecorder(out, to_yaml(cfg), meta, t0_s=t0_s, max_lag_s=lag)


def _with_log(summary: RunSummary, state: LogState | None) -> RunSummary:
    """The summary with how the log ended (when the run had one); an incomplete log is
    also reported as a warning."""
    if state is None:
        return summary
    if not state.complete:
        _log.warning("session log %s is incomplete: %s", state.path, state.reason)
    return msgspec.structs.replace(summary, log=state)


def run_summary(cfg: Config) -> RunSummary:
    """Summary only (for sweeps in worker processes)."""
    return run_experiment(cfg).summary
