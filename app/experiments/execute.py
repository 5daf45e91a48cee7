r"""Execute a previewed plan on the simulated testbed through the link, headless (issue 13).

:func:`execute_plan` previews the plan (refusing a no-go), builds the session the preview's
emulation ran (:func:`app.experiments.preview.plan_config`), runs it free through
:class:`app.engine.plan_run.PlanRun` (begin and steps on the uplink, telemetry on the
downlink) and compares: :func:`evaluate_executed` measures the executed motion with the
preview's own rules (events, every check), so predicted and executed are read alike.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import msgspec
import numpy as np

from app.config import Config, with_values
from app.engine.plan_run import ExecutedEvaluation, PlanOutcome, PlanRun
from app.engine.session import Session
from app.errors import EmulatorError
from app.experiments.preview import (
    EmulatedCycles,
    _emulation_run,
    emulation_config,
    plan_config,
    preview_plan,
    trajectory_of,
)
from app.experiments.preview_checks import events_of, world_checks
from app.experiments.runner import _open_log
from app.sim.truth import stack_truths
from app.types.plan import Plan
from app.types.preview import PreviewResult
from app.types.results import LogState


class NoGo(EmulatorError):
    """The plan's preview is a no-go: it is not executed."""

    def __init__(self, preview: PreviewResult) -> None:
        failed = [c for c in preview.checks if not c.passed]
        why = "; ".join(f"{c.name}: {c.reason}" for c in failed) or "no-go"
        super().__init__(f"plan {preview.plan!r} is a no-go in its preview, not executed: {why}")
        self.preview = preview


def evaluate_executed(run: PlanRun) -> ExecutedEvaluation:
    """The executed motion measured as the preview measures its emulation: events and
    every check (limb velocities differenced from the recorded angles; the servo targets
    as they were applied, after the link)."""
    stepped = [
        (r, q) for r, q in zip(run.rows, run.targets, strict=True) if r.t_s >= 0.0 and r.truth
    ]
    recs = [r for r, _ in stepped]
    t = np.array([r.t_s for r in recs])
    truth = stack_truths([r.truth for r in recs if r.truth is not None])
    q = truth.q_limbs_rad
    cycles = EmulatedCycles(
        t_s=t,
        truth=truth,
        qd_limbs_rad_s=np.gradient(q, t, axis=0) if len(t) > 1 else np.zeros_like(q),
        q_arm_rad=np.array([r.q_arm_true_rad for r in recs]).reshape(-1, 7),
        wrench_S=np.array([r.wrench_raw_S for r in recs]).reshape(-1, 6),
    )
    sup = run.session.controller.safety
    fault = sup.reason if sup.state.name == "FAULT" else None
    world = _emulation_run(run.plan, run.cfg, run.session, cycles, run.rest_rad, fault)
    world = dataclasses.replace(
        world, world="emulation", targets_rad=np.array([x for _, x in stepped])
    )
    events = events_of(world)
    checks = world_checks(world, run.plan, run.cfg, events)
    checks = [msgspec.structs.replace(c, world="executed") for c in checks]
    return ExecutedEvaluation(trajectory_of(world), events, checks)


def execution_config(plan: Plan, cfg: Config, keep_rig: bool = False) -> Config:
    """The session a plan executes in: its preview's emulation (simulated testbed, free
    running), or with ``keep_rig`` on cfg's rig and pacing (the interactive engine)."""
    out = emulation_config(plan, plan_config(plan, cfg))  # as the preview's emulation ran
    if keep_rig:
        out = with_values(out, {"rig": cfg.rig, "loop.pacing": cfg.loop.pacing})
    return out


class EngineSupport:
    """What the interactive engine needs to execute plans (app.engine.plan_run.PlanSupport)."""

    def config(self, plan: Plan, cfg: Config) -> Config:
        return execution_config(plan, cfg, keep_rig=True)

    def evaluate(self, run: PlanRun) -> ExecutedEvaluation:
        return evaluate_executed(run)


PLAN_SUPPORT = EngineSupport()
"""Pass to app.engine.engine.Engine (plan_support=...) to let it execute plans."""


def execute_plan(
    plan: Plan,
    plan_yaml: str,
    cfg: Config,
    out: Path | None = None,
    preview: PreviewResult | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[PlanOutcome, PreviewResult, LogState | None]:
    """Preview (unless given), then execute on the simulated testbed through ``cfg.link``;
    NoGo if the preview says no-go. Returns the outcome, the preview and how the log
    (``out``, MCAP) ended."""
    preview = preview_plan(plan, cfg) if preview is None else preview
    if preview.verdict != "go":
        raise NoGo(preview)
    cfg_x = execution_config(plan, cfg)
    recorder = None if out is None else _open_log(cfg_x, out)
    session = Session(cfg_x, recorder=recorder, truth_every_cycle=True)  # the comparison reads it
    log_state = None
    try:
        session.build()
        run = PlanRun(plan, plan_yaml, preview, session, evaluate_executed)
        run.write_header()
        total = session.schedule.duration_s - session.schedule.t_begin
        i = 0
        while run.active:
            if run.link_tick():
                session.go("plan link")
            if run.begun and run.active:
                if session.done:
                    run.finish("completed")
                    break
                run.apply_targets()
                run.after_step(session.step())
                if session.controller.safety.state.name == "FAULT":
                    run.finish(f"faulted: {session.controller.safety.reason}")
            run.advance()
            i += 1
            if progress is not None and i % 200 == 0:
                progress(min((session.t_s - session.schedule.t_begin) / total, 1.0))
        session.finish()
    finally:
        session.rig.close()
        if recorder is not None:
            log_state = recorder.finish()
    if progress is not None:
        progress(1.0)
    assert run.outcome is not None
    return run.outcome, preview, log_state


def _f(v: float | None, unit: str, scale: float = 1.0, digits: int = 4) -> str:
    return "-" if v is None or v != v else f"{v * scale:.{digits}g} {unit}".strip()


def format_outcome(out: PlanOutcome) -> str:
    """Predicted beside executed, as a text table (one block per predicted world)."""
    link = out.link
    lines = [
        f"plan {out.plan}: {out.status}",
        f"link: one-way delay {link['delay_s']:.4g} s, jitter {link['jitter_s']:.4g} s, "
        f"loss {link['loss']:.3g}",
        f"verdict: preview {out.preview_verdict}, checks on the executed motion "
        f"{out.executed_verdict or 'not evaluated'}",
    ]
    failed = [c for c in out.executed_checks if not c.passed]
    lines += [f"  failed on the executed motion: {c.name}: {c.reason}" for c in failed]
    if out.steps_lost or out.steps_stale:
        lines.append(f"steps lost on the link: {out.steps_lost}; stale: {out.steps_stale}")
    delays = [_f(d, "s", digits=3) for d in out.step_start_delay_s]
    lines.append(f"step start, session minus plan time: {', '.join(delays)}")
    for world, c in out.comparison.items():
        vat = c.velocity_after_touchdown
        lines += [
            f"executed vs predicted ({world}), plan time {c.t_common_s[0]:.3g}-"
            f"{c.t_common_s[1]:.3g} s:",
            f"{'':34s}{'predicted':>14s}{'executed':>14s}{'error':>14s}",
        ]
        for name, ev in (("touchdown", c.touchdown), ("lift-off", c.liftoff)):
            lines.append(
                f"  {name + ' [s]':32s}{_f(ev.predicted_s, ''):>14s}{_f(ev.executed_s, ''):>14s}"
                f"{_f(ev.error_s, 'ms', 1e3):>14s}"
            )
        rel = _f(vat.relative_error, "%", 100.0, 3)
        lines.append(
            f"  {'speed after touchdown [m/s]':32s}{_f(vat.speed_predicted_m_s, ''):>14s}"
            f"{_f(vat.speed_executed_m_s, ''):>14s}{rel:>14s}  ({vat.rule})"
        )
        for label, st, unit, scale in (
            ("base position", c.position_m, "mm", 1e3),
            ("base attitude", c.attitude_rad, "deg", 180.0 / 3.141592653589793),
            ("base velocity", c.velocity_m_s, "mm/s", 1e3),
            ("base angular velocity", c.angular_velocity_rad_s, "deg/s", 180.0 / 3.141592653589793),
        ):
            lines.append(
                f"  {label + ' error':32s}RMS {_f(st.rms, unit, scale, 3):>12s}"
                f"   max {_f(st.max, unit, scale, 3):>12s}"
            )
    return "\n".join(lines)
