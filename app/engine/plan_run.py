r"""A plan executed on a session through the communication link (issue 13, part 4).

Everything the operator sends crosses the uplink (:class:`app.control.link.Link`): first
*begin* (the robot's run starts when it arrives: settle, launch, then the plan's time 0),
then each step at its plan time as the operator's console plays the plan. With the robot's
run starting at begin's arrival :math:`a_b` at experiment time :math:`t_{begin}`, the
console sends step k at :math:`t_{start,k} - t_{begin}` after begin, and the robot starts
it at its arrival (:class:`app.control.link.ArrivalClock`), at session time

.. math:: s_k = t_{start,k} + (d_k - d_b),

so a constant delay leaves the plan exactly as previewed (the operator only sees it later)
and the jitter moves each step by the difference of two delays. Telemetry (base pose and
velocity, ``link.telemetry_hz``) comes back on the downlink, so the operator's view is
one delay old, beside the live one.

The caller owns the loop (:class:`app.engine.engine.Engine` interactively,
:func:`app.experiments.execute.execute_plan` headless); per control cycle it calls
:meth:`PlanRun.link_tick`, then, while the world runs, :meth:`PlanRun.apply_targets`,
``session.step()``, :meth:`PlanRun.after_step`, and :meth:`PlanRun.advance` at the end.
:meth:`PlanRun.finish` evaluates what happened (``evaluator``: the preview's events and
checks on the executed motion, from the experiments floor) and writes the comparison.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import msgspec
import numpy as np

from app.analysis.plan_compare import PlanComparison, Track, compare, errors_at
from app.config import Config
from app.control.link import ArrivalClock, Link, LinkParams
from app.control.plan_schedule import limb_targets_rad
from app.engine.session import Session
from app.errors import EmulatorError
from app.model.astro import rest_posture_rad
from app.recording import channels as ch
from app.types.execution import (
    Attachment,
    LinkRecord,
    PlanComparisonRecord,
    PlanError,
    PlanSample,
    PlanVerdict,
)
from app.types.plan import Plan
from app.types.preview import Check, Events, PreviewResult, Trajectory
from app.types.telemetry import CycleRecord

BEGIN_MARGIN_S = 1.0
"""A begin command not arrived this long after the link's longest delay is lost [s]."""


@dataclass(frozen=True)
class Telemetry:
    """One telemetry sample of the robot (what the downlink carries)."""

    t_s: float
    """Session time of the sample [s]."""
    p_B_W: np.ndarray
    """(3,) [m]"""
    v_B_W: np.ndarray
    """(3,) [m/s]"""


class ExecutedEvaluation(msgspec.Struct, frozen=True):
    """The preview's measures applied to what happened (built by the evaluator)."""

    trajectory: Trajectory
    events: Events
    checks: list[Check]


Evaluator = Callable[["PlanRun"], ExecutedEvaluation]
"""Evaluates a finished run (app.experiments.execute.evaluate_executed)."""


class PlanSupport(Protocol):
    """What the engine needs from the experiments floor to execute plans (given at
    construction: app.experiments.execute.PLAN_SUPPORT)."""

    def config(self, plan: Plan, cfg: Config) -> Config:
        """The session configuration the plan runs in (its preview's), on cfg's rig."""
        ...

    def evaluate(self, run: PlanRun) -> ExecutedEvaluation:
        """The preview's events and checks on the executed motion."""
        ...


def preview_key(plan_yaml: str, m: Any, K: Any, C: Any, tilt_deg: float, friction: float) -> str:
    """What a preview is valid for: the plan text and the operator's parameters (the
    plan sets gravity and the approach itself). A changed value gives another key."""
    text = plan_yaml + repr([list(map(float, v)) for v in (m, K, C)]) + repr((tilt_deg, friction))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class PlanStatus:
    """A plan's execution as the console shows it (in every snapshot while one exists)."""

    plan: str
    state: str
    """'waiting' (begin in flight), 'running', 'completed', 'aborted', 'faulted', 'lost'."""
    link: dict[str, float]
    t_link_s: float
    """Time since the operator sent begin [s]."""
    t_plan_s: float | None
    """Plan time the robot runs [s] (None before its first step)."""
    step: int
    """Active step (-1 before the first)."""
    n_steps: int
    live: Telemetry | None
    """The robot's newest state (undelayed)."""
    delayed: Telemetry | None
    """The newest state the operator has received (one downlink delay old)."""
    executed: np.ndarray
    """(n, 4) t [s], z [m], v_z [m/s], position error [m], at the predicted samples."""
    predicted: np.ndarray
    """(k, 3) t [s], z [m], v_z [m/s] of the compared prediction."""
    outcome: PlanOutcome | None


class PlanOutcome(msgspec.Struct, frozen=True):
    """How a plan's execution went, predicted beside executed (``mgemu execute --json``)."""

    plan: str
    status: str
    """'completed', 'aborted: <why>', 'faulted: <why>' or 'lost: <why>'."""
    link: dict[str, float]
    """{'delay_s', 'jitter_s', 'loss'} [s, s, -]."""
    preview_verdict: str
    executed_verdict: str | None
    """The preview's checks on the executed motion (None: not evaluated)."""
    executed_checks: list[Check]
    predicted_events: dict[str, Events]
    """By world ('emulation', 'reference')."""
    executed_events: Events | None
    comparison: dict[str, PlanComparison]
    """Executed against each predicted world."""
    steps_lost: list[int]
    steps_stale: list[int]
    step_start_delay_s: list[float | None]
    """Per step: session time it started minus its plan time [s] (None: never ran)."""


def link_params(cfg: Config) -> LinkParams:
    """The link of ``cfg.link``."""
    delay, jitter, loss = cfg.link.delay_jitter_loss
    return LinkParams(delay, jitter, loss)


def link_dict(p: LinkParams) -> dict[str, float]:
    return {"delay_s": p.delay_s, "jitter_s": p.jitter_s, "loss": p.loss}


def _track(traj: Trajectory) -> Track:
    return Track.of(traj)


class PlanRun:
    """One plan on one session, through the link."""

    def __init__(
        self,
        plan: Plan,
        plan_yaml: str,
        preview: PreviewResult,
        session: Session,
        evaluator: Evaluator | None = None,
    ) -> None:
        if preview.verdict != "go":
            raise EmulatorError(f"plan {plan.name!r} is a no-go in its preview: not executed")
        self.plan, self.plan_yaml, self.preview = plan, plan_yaml, preview
        self.session, self.cfg = session, session.cfg
        self.evaluator = evaluator
        self.params = link_params(self.cfg)
        seed = self.cfg.link.seed
        self.uplink: Link[tuple[str, int]] = Link(self.params, seed)
        self.downlink: Link[Telemetry] = Link(self.params, seed + 1)
        self.clock = ArrivalClock(
            [s.t_start_s for s in plan.steps], [s.duration_s for s in plan.steps], session.dt
        )
        self.rest_rad = rest_posture_rad(self.cfg.robot)
        t_begin = session.schedule.t_begin
        self._outbox: list[tuple[float, str, int]] = [(0.0, "begin", -1)] + [
            (s.t_start_s - t_begin, "step", k) for k, s in enumerate(plan.steps)
        ]
        self._outbox.sort(key=lambda x: x[0])
        self._pending: list[int] = []
        """Steps that arrived before begin (they start with the run)."""
        self.t_link_s = 0.0
        """The link's clock: 0 when the operator sent begin [s]."""
        self.state = "waiting"
        """'waiting' (begin in flight), 'running', then the final status."""
        self.lost: list[int] = []
        self.rows: list[CycleRecord] = []
        self.targets: list[np.ndarray] = []
        """Servo targets applied during each stepped cycle (rest when none) [rad]."""
        self.live: Telemetry | None = None
        self.delayed: Telemetry | None = None
        """The newest telemetry the operator has (one link delay old)."""
        self.series: list[tuple[float, float, float, float]] = []
        """(t_s, z_exec [m], vz_exec [m/s], position error [m]) at the predicted samples."""
        self.outcome: PlanOutcome | None = None
        self._telemetry_every = max(1, round(1.0 / (self.cfg.link.telemetry_hz * session.dt)))
        self._next = 0
        """The next predicted sample to compare with (the running error is taken at the
        prediction's own samples, every 10 ms)."""
        self._n = 0
        world = "emulation" if "emulation" in preview.predicted else "reference"
        self.compare_world = world
        self.predicted = {w: _track(p.trajectory) for w, p in preview.predicted.items()}

    # ---------------------------------------------------------------- the log

    @property
    def recorder(self) -> Any:
        return self.session.recorder

    def write_header(self) -> None:
        """The plan YAML (attachment), the preview's verdict and predicted motion."""
        rec = self.recorder
        if rec is None:
            return
        t0 = self.session.schedule.t_begin
        rec.write_preview(
            Attachment(ch.PLAN_ATTACHMENT, "application/yaml", self.plan_yaml.encode(), t0)
        )
        rec.write_preview(self._verdict(t0, "preview", self.preview.verdict, self.preview.checks))
        for world, tr in self.predicted.items():
            for i in range(len(tr.t_s)):
                t = float(tr.t_s[i])
                rec.write_preview(
                    PlanSample(world, t, t, tr.p_B_W[i], tr.quat_W_B[i], tr.v_B_W[i], tr.w_B_W[i])
                )

    @staticmethod
    def _verdict(t_s: float, source: str, verdict: str, checks: list[Check]) -> PlanVerdict:
        return PlanVerdict(t_s, source, verdict, tuple(msgspec.to_builtins(c) for c in checks))

    def _log_packet(
        self, t_s: float, kind: str, step: int, status: str, sent_s: float, delay: float | None
    ) -> None:
        if self.recorder is not None:
            self.recorder.write_preview(
                LinkRecord(t_s, "uplink", kind, step, status, sent_s, delay)
            )

    # ---------------------------------------------------------------- per cycle

    @property
    def begun(self) -> bool:
        return self.state != "waiting"

    @property
    def active(self) -> bool:
        """Begin in flight or the plan running (not finished)."""
        return self.outcome is None

    def _session_log_t(self) -> float:
        """The session time to stamp link records with (its start before the run)."""
        s = self.session
        return s.t_s if self.begun else s.schedule.t_begin

    def link_tick(self) -> bool:
        """Send what is due, deliver what arrived; True when begin arrived just now (the
        caller starts the run)."""
        t = self.t_link_s + 1e-9  # a packet due at this cycle's time is on it
        while self._outbox and self._outbox[0][0] <= t:
            sent_s, kind, step = self._outbox.pop(0)
            pkt = self.uplink.send(sent_s, (kind, step))
            if pkt.lost:
                self.lost.append(step)
                self._log_packet(self._session_log_t(), kind, step, "lost", sent_s, None)
        began = False
        for pkt in self.uplink.receive(t):
            kind, step = pkt.payload
            if kind == "begin":
                self.state, began = "running", True
                self._log_packet(
                    self._session_log_t(), kind, step, "arrived", pkt.sent_s, pkt.delay_s
                )
                continue
            if self.begun:
                fresh = self.clock.arrive(step, self.session.t_s)
                status = "arrived" if fresh else "stale"
            else:
                self._pending.append(step)
                status = "arrived"
            self._log_packet(self._session_log_t(), kind, step, status, pkt.sent_s, pkt.delay_s)
        if began:
            for step in self._pending:  # arrived first: they start with the run
                self.clock.arrive(step, self.session.schedule.t_begin)
            self._pending = []
        for tp in self.downlink.receive(t):
            if self.delayed is None or tp.payload.t_s > self.delayed.t_s:
                self.delayed = tp.payload
        if (
            not self.begun
            and -1 in self.lost
            and self.t_link_s > self.params.max_delay_s + BEGIN_MARGIN_S
        ):
            self.finish("lost: the begin command was lost on the link; nothing ran")
        return began

    def plan_time_s(self) -> float | None:
        """The plan time the robot runs now (None before its first step) [s]."""
        return self.clock.plan_time_s(self.session.t_s) if self.begun else None

    def apply_targets(self) -> None:
        """Before a step: the limb targets of the plan time the robot runs."""
        tau = self.plan_time_s()
        if tau is None:
            self.targets.append(self.rest_rad)
            return
        q = limb_targets_rad(self.plan, tau, self.rest_rad)
        s = self.session
        if not s.rig.set_limb_targets(q):
            raise EmulatorError(
                f"plan {self.plan.name!r}: limb motion is not supported on the {s.cfg.rig!r} rig"
            )
        s.controller.set_limb_posture(q)  # the payload's CoM follows the commanded posture
        if s.reference is not None:
            s.reference.set_limb_targets(q)
        self.targets.append(q)

    def after_step(self, rec: CycleRecord) -> None:
        """After a step: keep the record, the running error, the telemetry downlink."""
        self.rows.append(rec)
        self._n += 1
        body = rec.truth
        if body is None:
            return
        t = rec.t_s + self.session.dt  # the state at the cycle's end
        p, v = np.asarray(body.p_B_W), np.asarray(body.twist_B_W)[:3]
        if self._n % self._telemetry_every == 0:
            self.live = Telemetry(t, p, v)
            self.downlink.send(self.t_link_s, self.live)
        pred = self.predicted[self.compare_world]
        half = 0.5 * self.session.dt
        while self._next < len(pred.t_s) and pred.t_s[self._next] < t - half:
            self._next += 1  # samples the run skipped (it started late)
        if self._next >= len(pred.t_s) or abs(pred.t_s[self._next] - t) > half:
            return
        # at the predicted sample's own time: no interpolation of the prediction
        err = errors_at(pred, t, p, np.asarray(body.quat_W_B), v, np.asarray(body.twist_B_W)[3:])
        self._next += 1
        self.series.append((t, float(p[2]), float(v[2]), err[0]))
        if self.recorder is not None:
            self.recorder.write_preview(PlanError(t, t, *err))

    def status(self) -> PlanStatus:
        """For the console."""
        pred = self.predicted[self.compare_world]
        return PlanStatus(
            plan=self.plan.name,
            state=self.state,
            link=link_dict(self.params),
            t_link_s=self.t_link_s,
            t_plan_s=self.plan_time_s(),
            step=self.clock.active,
            n_steps=len(self.plan.steps),
            live=self.live,
            delayed=self.delayed,
            executed=np.array(self.series).reshape(-1, 4),
            predicted=np.stack([pred.t_s, pred.p_B_W[:, 2], pred.v_B_W[:, 2]], axis=1),
            outcome=self.outcome,
        )

    def advance(self) -> None:
        """End of a cycle: the link's clock moves on by dt."""
        self.t_link_s += self.session.dt

    # ---------------------------------------------------------------- the end

    def step_start_delay_s(self) -> list[float | None]:
        """Per step: session time it started minus its plan time [s] (None: never ran)."""
        return [self.clock.shift_s(k) for k in range(len(self.plan.steps))]

    def finish(self, status: str) -> PlanOutcome:
        """Evaluate the executed motion against the preview; write the comparison."""
        if self.outcome is not None:
            return self.outcome
        ev = self._evaluate()
        comparisons: dict[str, PlanComparison] = {}
        if ev is not None and len(ev.trajectory.t_s) >= 2:
            exe = _track(ev.trajectory)
            exe_events = (ev.events.touchdown_s, ev.events.liftoff_s)
            for world, pred in self.preview.predicted.items():
                pe = (pred.events.touchdown_s, pred.events.liftoff_s)
                comparisons[world] = compare(self.predicted[world], exe, pe, exe_events, world)
        checks = ev.checks if ev is not None else []
        verdict = None if ev is None else ("go" if all(c.passed for c in checks) else "no-go")
        self.outcome = PlanOutcome(
            plan=self.plan.name,
            status=status,
            link=link_dict(self.params),
            preview_verdict=self.preview.verdict,
            executed_verdict=verdict,
            executed_checks=checks,
            predicted_events={w: p.events for w, p in self.preview.predicted.items()},
            executed_events=ev.events if ev is not None else None,
            comparison=comparisons,
            steps_lost=[k for k in self.lost if k >= 0],
            steps_stale=list(self.clock.stale),
            step_start_delay_s=self.step_start_delay_s(),
        )
        if not status.startswith("completed") or self.state == "running":
            self.state = status.split(":")[0]
        self._write_outcome(checks, verdict)
        return self.outcome

    def _evaluate(self) -> ExecutedEvaluation | None:
        stepped = [r for r in self.rows if r.t_s >= 0.0 and r.truth is not None]
        if self.evaluator is None or len(stepped) < 2:
            return None
        return self.evaluator(self)

    def _write_outcome(self, checks: list[Check], verdict: str | None) -> None:
        rec, out = self.recorder, self.outcome
        if rec is None or out is None:
            return
        t = self.session.t_s
        if verdict is not None:
            rec.write_preview(self._verdict(t, "executed", verdict, checks))
        extra: dict[str, Any] = {
            "steps_lost": out.steps_lost,
            "steps_stale": out.steps_stale,
            "step_start_delay_s": out.step_start_delay_s,
            "uplink_sent": self.uplink.sent,
            "downlink_sent": self.downlink.sent,
            "downlink_lost": self.downlink.lost,
            "executed_verdict": verdict,
        }
        rec.write_preview(
            PlanComparisonRecord(
                t,
                self.plan.name,
                out.link,
                {w: msgspec.to_builtins(c) for w, c in out.comparison.items()},
                out.status,
                extra,
            )
        )
