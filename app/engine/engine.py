r"""The interactive engine: a session plus operator commands, snapshots and recording.

:class:`Engine` is single-threaded and process-agnostic (tests drive it directly); the
engine process (:mod:`app.engine.process`) wraps it with pacing and queues.
"""

from __future__ import annotations

import datetime as _dt
import logging
import threading
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from app import config as config_mod
from app.analysis.predictions import surface_normal_W
from app.config import Config, to_yaml
from app.engine.impact_tracker import ImpactTracker
from app.engine.loop import PeriodStats
from app.engine.messages import Command, ControlParams, Reply, Samples, Snapshot
from app.engine.plan_run import PlanRun, PlanSupport, preview_key
from app.engine.session import Session
from app.errors import ConfigError, EmulatorError
from app.model.mjcf import n_feet as mjcf_n_feet
from app.recording.live import LiveSpec
from app.types.results import ImpactMetrics, LiveImpact
from app.types.telemetry import CycleRecord

log = logging.getLogger(__name__)
SAMPLE_EVERY = 10
"""Cycles between plot samples sent to the console (100 Hz at 1 kHz)."""
EVENTS_KEPT = 40
"""Session events the snapshots carry (newest last)."""
FREE_ON_HARDWARE = (
    "{where}='free' is refused on the {rig!r} rig: a real arm runs in real time only "
    "(free pacing is for simulated rigs)"
)
HOLD_STATES = ("IDLE", "PAUSED")
"""Safety states in which a hardware arm gets stop() once (it holds still, its servo
watchdog disarmed) and no velocity command after; a simulated world just stays frozen."""


def who_of(payload: dict[str, Any]) -> str:
    """Who sent a command, for the log: 'client 3 (operator)', or 'console'."""
    cid = payload.get("client")
    role = payload.get("role", "")
    if cid is None:
        return str(role or "console")
    return f"client {cid}" + (f" ({role})" if role else "")


class Engine:
    """A session the operator can start, pause, reset, e-stop and re-parameterize."""

    def __init__(
        self,
        cfg: Config,
        log_dir: Path,
        record: bool = True,
        live: LiveSpec | None = None,
        plan_support: PlanSupport | None = None,
    ) -> None:
        """plan_support: what executing a plan needs from the experiments floor
        (app.experiments.execute.PLAN_SUPPORT); None: plans are refused."""
        self.plan_support = plan_support
        self.plan_run: PlanRun | None = None
        """The plan being executed, or the last one (its outcome), until the next Reset."""
        self.base_cfg = cfg
        self.live = live
        """Stream every log to a Foxglove WebSocket server there (None: no)."""
        self.cfg = cfg
        self.log_dir = Path(log_dir)
        self.recording = record
        self.pacing: str = cfg.loop.pacing
        self.recorder: Any = None
        self._closing: list[threading.Thread] = []
        self.log_path: Path | None = None
        self.logs: list[Path] = []
        self.last: CycleRecord | None = None
        self._samples: list[tuple[Any, ...]] = []
        self._impacts: list[LiveImpact] = []
        self.missed_deadlines = 0
        """Deadlines the paced loop missed while running, since the run's Start."""
        self.events: deque[dict[str, Any]] = deque(maxlen=EVENTS_KEPT)
        """The newest session events (operator actions, safety transitions) for the console."""
        self._events_seen = 0
        self._seen_state = ""
        self.reset()
        if self.cfg.loop.pacing == "free" and not self.session.rig.simulated:
            self.close()
            raise ConfigError(FREE_ON_HARDWARE.format(rig=self.cfg.rig, where="loop.pacing"))

    # ------------------------------------------------------------------ lifecycle

    def _open_recorder(self) -> None:
        from app.recording.process_writer import ProcessRecorder

        self.log_dir.mkdir(parents=True, exist_ok=True)
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")[:-3]
        self.log_path = self.log_dir / f"{self.cfg.experiment.name}-{stamp}.mcap"
        self.recorder = ProcessRecorder(
            self.log_path,
            to_yaml(self.cfg),
            {"experiment": self.cfg.experiment.name, "rig": self.cfg.rig},
            live=self.live,
        )
        self.logs.append(self.log_path)

    def _close_recorder(self, wait: bool = False) -> None:
        """Finish the current log. The recorder process may still be encoding a backlog
        (seconds for a long run), so by default it finishes in a thread of its own and the
        engine goes on; ``wait`` joins every pending close."""
        rec, self.recorder = self.recorder, None
        if rec is not None:
            th = threading.Thread(
                target=self._finish_log, args=(rec,), daemon=True, name="mgemu-log-close"
            )
            th.start()
            self._closing.append(th)
        if wait:
            for th in self._closing:
                th.join()
            self._closing = []

    @staticmethod
    def _finish_log(rec: Any) -> None:
        status = rec.finish()  # never raises; the file keeps everything up to a failure
        if not status.complete:
            log.error("session log %s is incomplete: %s", status.path, status.reason)

    def reset(self, who: str = "") -> None:
        """Rebuild the world at the experiment's start state: safety IDLE, the arm holds."""
        old: Session | None = getattr(self, "session", None)
        pr: PlanRun | None = getattr(self, "plan_run", None)
        if pr is not None and pr.active:
            pr.finish(f"aborted: reset by {who or 'the operator'}")
        self.plan_run = None
        if old is not None:
            if not old.done:
                old.finish(f"reset by {who or 'the operator'}")  # the log records why
            self._collect_events()
            old.rig.close()
        self._close_recorder()
        if self.recording:
            self._open_recorder()
        self.session = Session(  # the live impact table reads the truth of every cycle
            self.cfg, recorder=self.recorder, keep_history=False, truth_every_cycle=True
        )
        self._events_seen = 0
        self.session.build()
        self._seen_state = ""
        self._enter_stop()  # a hardware arm holds still until Start
        self.missed_deadlines = 0
        self.last = None
        self._samples = []
        self._impacts = []
        self._trackers = self._new_trackers()

    def _new_trackers(self) -> dict[str, ImpactTracker]:
        s = self.session
        normal = surface_normal_W(self.cfg.surface.tilt_deg)
        n_feet = mjcf_n_feet(self.cfg)
        return {
            w: ImpactTracker(s.body, normal, n_feet, self.cfg.loop.dt, 4.0)
            for w in ("emulation", "reference")
        }

    def close(self) -> None:
        if self.session is not None:
            if not self.session.done:
                self.session.finish("console closed")
            self.session.rig.close()
        self._close_recorder(wait=True)

    # ------------------------------------------------------------------ commands

    @property
    def running(self) -> bool:
        """The world steps (safety RUNNING)."""
        return self.session.controller.safety.state.name == "RUNNING"

    @property
    def state(self) -> str:
        """The safety state's name."""
        return self.session.controller.safety.state.name

    def handle(self, cmd: Command) -> Reply:
        """Apply one operator command; a refusal comes back with the controller's reason.

        Every command is an event in the session log with who sent it (payload
        ``client`` and ``role``, set by the console)."""
        who = who_of(cmd.payload)
        try:
            fn = getattr(self, f"_cmd_{cmd.kind}")
        except AttributeError:
            return Reply(cmd.seq, False, f"unknown command {cmd.kind!r}")
        try:
            msg = fn(cmd.payload)
        except EmulatorError as exc:
            self._note(cmd, who, False, str(exc))
            return Reply(cmd.seq, False, str(exc))
        self._note(cmd, who, True, msg or "")
        return Reply(cmd.seq, True, msg or "")

    def _note(self, cmd: Command, who: str, ok: bool, message: str) -> None:
        if cmd.kind in ("log", "shutdown"):
            return
        data: dict[str, Any] = {k: v for k, v in cmd.payload.items() if k not in ("role",)}
        if cmd.kind == "execute":  # the plan by name (its YAML is attached to the log)
            plan = data.pop("plan", None)
            data = {k: v for k, v in data.items() if k not in ("preview", "plan_yaml")}
            data["plan"] = getattr(plan, "name", "?")
        data |= {"action": cmd.kind, "who": who, "ok": ok}
        text = f"{cmd.kind}{'' if ok else ' refused'} by {who}"
        self.session.log_event("operator", text + (f": {message}" if message else ""), **data)
        self._collect_events()

    def _cmd_log(self, p: dict) -> str:
        """A console notice (takeover, disconnect, throttled unlock) for the session log."""
        data = {k: v for k, v in p.items() if k not in ("kind", "message")}
        self.session.log_event(str(p.get("kind", "console")), str(p.get("message", "")), **data)
        self._collect_events()
        return ""

    def _cmd_start(self, p: dict) -> str:
        who = who_of(p)
        state = self.state
        if state == "FAULT":
            raise EmulatorError(
                "safety FAULT: press Acknowledge fault, then Reset, before starting"
            )
        if state == "RUNNING":
            return "already running"
        if state == "STOPPED" or self.session.done:
            self.reset(who)
        s = self.session
        sup = s.controller.safety
        if sup.state.name == "PAUSED":
            sup.start(s.t_s, who)
            s.drain_safety_events()
            return "resumed"
        if not s.rig.simulated and s.rig.sensor.read() is None:
            raise EmulatorError("not started: no F/T sample from the sensor yet")
        sup.arm(s.t_s, who)
        s.drain_safety_events()
        if not s.hold_check() or sup.state.name != "ARMED":  # armed on a fresh reading
            self._enter_stop()
            raise EmulatorError(f"not started: {sup.reason or sup.violation}")
        sup.start(s.t_s, who)
        s.drain_safety_events()
        self.missed_deadlines = 0
        return "running"

    def _cmd_pause(self, p: dict) -> str:
        s = self.session
        sup = s.controller.safety
        if sup.state.name != "RUNNING":
            raise EmulatorError(f"nothing to pause: safety {sup.state.name}")
        reason = str(p.get("reason") or "operator pause")
        sup.pause(s.t_s, reason, who_of(p))
        s.drain_safety_events()
        self._enter_stop()
        return f"paused: {reason}"

    def _cmd_reset(self, p: dict) -> str:
        sup = self.session.controller.safety
        if sup.state.name == "FAULT" and not sup.acknowledged:
            raise EmulatorError("safety FAULT: press Acknowledge fault before Reset")
        self.reset(who_of(p))
        return "reset"

    def _cmd_estop(self, p: dict) -> str:
        """Halt everything now: the arm stops, the world, reference and schedule freeze
        (nothing steps outside RUNNING), FAULT until acknowledged and reset."""
        s = self.session
        s.rig.arm.brake()  # the bridge's BRAKE latches until the fault is acknowledged
        s.controller.safety.estop(s.t_s, who_of(p), str(p.get("why", "")))
        s.drain_safety_events()
        self._seen_state = "FAULT"  # stopped just now
        return "emergency stop: everything halted"

    def _cmd_ack_fault(self, p: dict) -> str:
        """The operator acknowledges the FAULT (Reset is allowed after this)."""
        s = self.session
        if (why := s.rig.arm.release_blocker()) is not None:  # e.g. a live hardware E-STOP
            raise EmulatorError(f"cannot acknowledge the fault: {why}")
        s.controller.safety.acknowledge(s.t_s, who_of(p))
        s.drain_safety_events()
        return "fault acknowledged; press Reset to rebuild the world"

    def _enter_stop(self) -> None:
        """On entering FAULT: brake() the arm (latched until the fault is acknowledged and
        reset); on entering STOPPED (and, on hardware, IDLE or PAUSED): stop() it (it holds
        still). Once; outside RUNNING no velocity command goes out at all."""
        state = self.state
        if state == self._seen_state:
            return
        self._seen_state = state
        arm = self.session.rig.arm
        if state == "FAULT":
            arm.brake()
        elif state == "STOPPED" or (state in HOLD_STATES and not self.session.rig.simulated):
            arm.stop()

    def _cmd_set_params(self, p: dict) -> str:
        from app.control.admittance import AdmittanceParams

        ctl = self.session.controller
        notes = []
        if any(k in p for k in ("m", "K", "C")):
            cur = ctl.params
            new = AdmittanceParams(
                m=np.asarray(p.get("m", cur.m), float),
                K=np.asarray(p.get("K", cur.K), float),
                C=np.asarray(p.get("C", cur.C), float),
            )
            ctl.set_params(new)  # raises ControllerError with the reason if refused
            self._update_cfg(
                controller={"m": new.m.tolist(), "K": new.K.tolist(), "C": new.C.tolist()}
            )
            notes.append(f"m, K, C ramping over {self.cfg.controller.ramp_time_s} s")
        if "gravity_m_s2" in p:
            g = float(p["gravity_m_s2"])
            self._update_cfg(controller={"gravity": {"preset": "custom", "custom_m_s2": g}})
            ctl.gravity_m_s2 = g
            notes.append(f"gravity {g:.3g} m/s^2")
        later = {}
        if "landing_velocity_m_s" in p:
            later["experiment"] = {"landing_velocity_m_s": float(p["landing_velocity_m_s"])}
        if "tilt_deg" in p or "friction" in p:
            later["surface"] = {k: float(p[k]) for k in ("tilt_deg", "friction") if k in p}
        if later:
            self._update_cfg(**later)
            notes.append("landing velocity / surface apply at the next Reset")
        if self.recorder is not None:
            self.recorder.write_params(self.session.t_s, self.session.params())
        return "; ".join(notes)

    def _update_cfg(self, **sections: Any) -> None:
        data = self.cfg.model_dump(mode="json")
        self.cfg = config_mod.validate(config_mod.deep_merge(data, sections))

    def _cmd_set_experiment(self, p: dict) -> str:
        name = str(p["name"])
        cfg = config_mod.load(name)
        keep = {
            "rig": self.base_cfg.rig,
            "console": self.base_cfg.console.model_dump(),
            "hardware": self.base_cfg.hardware.model_dump(),
        }
        self.cfg = config_mod.validate(config_mod.deep_merge(cfg.model_dump(mode="json"), keep))
        self.reset(who_of(p))
        return f"experiment {name} loaded"

    def _cmd_set_pacing(self, p: dict) -> str:
        pacing = str(p["pacing"])
        if pacing not in ("realtime", "free"):
            raise EmulatorError(f"pacing must be 'realtime' or 'free', got {pacing!r}")
        if pacing == "free" and not self.session.rig.simulated:
            raise EmulatorError(FREE_ON_HARDWARE.format(rig=self.cfg.rig, where="pacing"))
        self.pacing = pacing
        return f"pacing {pacing}"

    def _cmd_record(self, p: dict) -> str:
        on = bool(p.get("on", True))
        self.recording = on
        if on and self.recorder is None:
            self._open_recorder()
            rec: Any = self.recorder
            self.session.recorder = rec
            rec.write_params(self.session.t_s, self.session.params())
        elif not on and self.recorder is not None:
            self.session.recorder = None
            self._close_recorder()
        return "recording on" if on else "recording off"

    def _cmd_shutdown(self, _: dict) -> str:
        return "shutting down"

    # ------------------------------------------------------------------ plans

    def _cmd_execute(self, p: dict) -> str:
        """Execute a previewed plan through the link: payload {"plan": Plan, "plan_yaml":
        str, "preview": PreviewResult, "key": preview_key of the parameters it ran with}.
        The world is rebuilt in the plan's configuration; the run starts when begin
        arrives."""
        if self.plan_support is None:
            raise EmulatorError("this engine was started without plan support: plans refused")
        if self.plan_run is not None and self.plan_run.active:
            raise EmulatorError(f"plan {self.plan_run.plan.name!r} is running: Abort it first")
        if self.state == "FAULT":
            raise EmulatorError("safety FAULT: acknowledge and Reset before executing a plan")
        if not self.session.rig.simulated or self.cfg.rig == "kinematic":
            raise EmulatorError(f"limb motion is not supported on the {self.cfg.rig!r} rig")
        plan, preview, text = p["plan"], p["preview"], str(p["plan_yaml"])
        if preview.verdict != "go" or preview.plan != plan.name:
            raise EmulatorError(f"plan {plan.name!r} has no passing preview: not executed")
        c = self._control_params()
        if p.get("key") != preview_key(text, c.m, c.K, c.C, c.tilt_deg, c.friction):
            raise EmulatorError("the parameters changed since the preview: preview again")
        self.cfg = self.plan_support.config(plan, self.cfg)
        self.reset(who_of(p))
        run = PlanRun(plan, text, preview, self.session, self.plan_support.evaluate)
        run.write_header()
        self.plan_run = run
        delay = run.params.delay_s
        return f"plan {plan.name} sent; its begin command reaches the robot in {delay:.3g} s"

    def _cmd_abort(self, p: dict) -> str:
        """Stop the plan now (the lab's own stop: not through the link), hold the robot
        (pause: the arm holds, the limbs keep their targets), log why."""
        run = self.plan_run
        if run is None or not run.active:
            raise EmulatorError("no plan is running")
        why = str(p.get("why") or "operator abort")
        run.finish(f"aborted: {why} ({who_of(p)})")
        if self.state == "RUNNING":
            self._cmd_pause({**p, "reason": f"plan {run.plan.name} aborted: {why}"})
        return f"plan {run.plan.name} aborted: {why}; the robot holds"

    def _plan_cycle_end(self, run: PlanRun | None, done: str | None) -> None:
        """End of a cycle of a plan run: its link clock moves on; it finishes when the
        session is done or faulted."""
        if run is None:
            return
        if done is None and self.state == "FAULT":
            done = f"faulted: {self.session.controller.safety.reason}"
        if done is not None and run.begun and run.active:
            run.finish(done)
            self.session.log_event("plan", f"plan {run.plan.name} {done}")
            self._collect_events()
        run.advance()

    # ------------------------------------------------------------------ stepping

    def tick(self) -> bool:
        """One control cycle: a step of the world if RUNNING, else a hold cycle (checks
        run, the arm holds or stays stopped). Returns whether the world moved."""
        s = self.session
        pr = self.plan_run if self.plan_run is not None and self.plan_run.active else None
        if pr is not None and pr.link_tick():  # the plan's begin arrived: the run starts
            self.handle(Command("start", {"role": "plan link"}))
        try:
            if not self.running:
                s.hold_check()
                self._enter_stop()
                self._plan_cycle_end(pr, None)
                return False
            if s.done:
                s.finish()
                self._enter_stop()
                self._plan_cycle_end(pr, "completed")
                return False
            if pr is not None:
                pr.apply_targets()
            rec = s.step()
        except EmulatorError as exc:  # e.g. the simulation diverged: stop safely, say why
            s.rig.arm.stop()
            s.controller.safety.fault(s.t_s, str(exc))
            s.drain_safety_events()
            self._enter_stop()
            self._plan_cycle_end(pr, None)
            return False
        self._enter_stop()
        if pr is not None:
            pr.after_step(rec)
        self._plan_cycle_end(pr, None)
        self.last = rec
        if s.cycle % SAMPLE_EVERY == 0:
            ref_v = rec.reference.vcom_W if rec.reference is not None else np.full(3, np.nan)
            v_meas = rec.truth.twist_B_W if rec.truth is not None else rec.v
            self._samples.append((rec.t_s, rec.wrench_comp_B_W, v_meas, rec.p_tip_W, ref_v))
        for world, body in (("emulation", rec.truth), ("reference", rec.reference)):
            if body is not None:
                metrics = self._trackers[world].push(rec.t_s, body)
                if metrics is not None:
                    self._impact_row(world, metrics)
        return True

    def _impact_row(self, world: str, metrics: ImpactMetrics) -> None:
        """The impact table's row of one world, with the eq. (20)-(21) predictions."""
        from app.analysis.predictions import predict_from_config

        pred = predict_from_config(self.cfg, metrics.approach_velocity)
        row = LiveImpact(
            world=world,
            metrics=metrics,
            predicted_duration_s=pred.contact_duration_s,
            predicted_peak_force_N=pred.contact_force_peak_N,
            predicted_mean_force_N=pred.contact_force_mean_N,
            predicted_feet=pred.foot_regime if pred.limb_normal_stiffness_N_m else "",
        )
        self._impacts = [r for r in self._impacts if r.world != world] + [row]
        self._impacts.sort(key=lambda r: r.world)

    # ------------------------------------------------------------------ snapshots

    def snapshot(
        self, loop_rate_hz: float = 0.0, rtf: float = 0.0, loop_stats: PeriodStats | None = None
    ) -> Snapshot:
        s = self.session
        rec = self.last
        truth = s.rig.truth()
        robot = truth.robot if truth is not None else None
        samples = self._drain_samples()
        q_arm = truth.q_arm_rad if truth is not None else s.rig.arm.read().q_rad
        poses = s.controller.poses(np.asarray(q_arm))
        ref = rec.reference if rec is not None else None
        foot_pos = truth.p_feet_W if truth is not None else np.zeros((0, 3))
        return Snapshot(
            t_s=s.t_s,
            experiment=self.cfg.experiment.name,
            running=self.running,
            pacing=self.pacing,
            loop_rate_hz=loop_rate_hz,
            real_time_factor=rtf,
            safety_state=s.controller.safety.state.name,
            safety_reason=s.controller.safety.reason,
            contact=bool(robot is not None and np.any(np.abs(robot.foot_force_W) > 1e-6)),
            q_arm_rad=np.asarray(q_arm, float),
            p_B_W=robot.p_B_W if robot is not None else poses.T_W_B.p,
            quat_W_B=robot.quat_W_B if robot is not None else poses.T_W_B.quat(),
            q_limbs_rad=robot.q_limbs_rad if robot is not None else np.zeros(0),
            foot_force_W=robot.foot_force_W if robot is not None else np.zeros((0, 3)),
            foot_pos_W=np.asarray(foot_pos, float),
            wrench_S=rec.wrench_raw_S if rec is not None else np.zeros(6),
            p_S_W=poses.T_W_S.p,
            quat_W_S=poses.T_W_S.quat(),
            reference_p_B_W=ref.p_B_W if ref is not None else None,
            reference_quat_W_B=ref.quat_W_B if ref is not None else None,
            samples=samples,
            params=self._control_params(),
            impacts=tuple(self._impacts),
            recording=self.recorder is not None,
            log_path=str(self.log_path) if self.recorder is not None else None,
            missed_deadlines=self.missed_deadlines,
            loop_stats=loop_stats,
            safety_acknowledged=s.controller.safety.acknowledged,
            events=self._snapshot_events(),
            plan=self.plan_run.status() if self.plan_run is not None else None,
        )

    def _control_params(self) -> ControlParams:
        ctl = self.session.controller
        return ControlParams(
            m=tuple(ctl.params.m.tolist()),
            K=tuple(ctl.params.K.tolist()),
            C=tuple(ctl.params.C.tolist()),
            gravity_m_s2=float(ctl.gravity_m_s2),
            landing_velocity_m_s=self.cfg.experiment.landing_velocity_m_s,
            tilt_deg=self.cfg.surface.tilt_deg,
            friction=self.cfg.surface.friction,
            ramp_time_s=self.cfg.controller.ramp_time_s,
        )

    def _snapshot_events(self) -> list[dict[str, Any]]:
        self._collect_events()
        return list(self.events)

    def _collect_events(self) -> None:
        """Copy the session's new events into the bounded list the snapshots carry."""
        evs = self.session.events
        for ev in evs[self._events_seen :]:
            row: dict[str, Any] = {"t_s": ev.t_s, "kind": ev.kind, "message": ev.message}
            for key in ("client", "who"):
                if key in ev.data:
                    row[key] = ev.data[key]
            self.events.append(row)
        self._events_seen = len(evs)

    def _drain_samples(self) -> Samples:
        rows, self._samples = self._samples, []
        if not rows:
            z = np.zeros((0, 6))
            return Samples(np.zeros(0), z, z, np.zeros((0, 3)), np.zeros((0, 3)))
        t, w, v, p, r = zip(*rows, strict=True)
        return Samples(np.array(t), np.array(w), np.array(v), np.array(p), np.array(r))
