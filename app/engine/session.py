r"""A session: one rig, the emulation controller, the reference world and the recorder,
stepped one control cycle at a time.

``Session.step()`` is the whole cycle; pacing (real time or free-running) lives in
:mod:`app.engine.loop`, so physics results never depend on the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from app.config import Config, to_yaml
from app.control.emulation import ControllerOutput, EmulationController
from app.control.safety import SafetyInputs
from app.control.schedule import Schedule
from app.errors import EmulatorError
from app.model.emulated import check_reference_body, emulated_body
from app.model.start_pose import default_start
from app.types.rig import ArmState, Rig, RigTruth
from app.types.telemetry import BodyTruth, CycleRecord, Event

if TYPE_CHECKING:
    from app.sim.reference_ahead import ReferenceAhead

_ZERO7 = np.zeros(7)


SIMULATED_RIGS = ("sim", "kinematic")
"""The rigs :func:`make_rig` builds in simulation (the others drive devices)."""


def make_rig(cfg: Config) -> Rig:
    """The rig the config asks for (sim by default)."""
    if cfg.rig == "sim":
        from app.sim.testbed import SimRig

        return SimRig(cfg)
    if cfg.rig == "kinematic":
        from app.sim.kinematic import KinematicRig

        return KinematicRig(cfg)
    if cfg.rig == "fake-hardware":
        from app.hardware.rig import start_fake_hardware

        rig, _stop = start_fake_hardware(cfg, cfg.hardware.fake_arm_missed_cycles, in_process=False)
        return rig
    from app.hardware.rig import HardwareRig

    return HardwareRig.from_config(cfg)


@dataclass
class History:
    """Arrays kept in memory for the end-of-run summary (the MCAP log has everything)."""

    t_s: list[float] = field(default_factory=list)
    truth: list[BodyTruth] = field(default_factory=list)
    reference: list[BodyTruth] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)
    wrench: list[np.ndarray] = field(default_factory=list)

    def add(self, rec: CycleRecord) -> None:
        if rec.t_s < 0.0:
            return
        self.t_s.append(rec.t_s)
        self.v.append(rec.v)
        self.wrench.append(rec.wrench_comp_B_W)
        if rec.truth is not None:
            self.truth.append(rec.truth)
        if rec.reference is not None:
            self.reference.append(rec.reference)


class Session:
    """Everything one experiment needs, stepped by the caller."""

    def __init__(
        self,
        cfg: Config,
        rig: Rig | None = None,
        recorder: Any | None = None,
        keep_history: bool = True,
        truth_every_cycle: bool | None = None,
        reference_ahead: bool = False,
    ):
        """keep_history: keep every cycle in memory for the end-of-run summary (headless
        runs); the interactive engine, which may run for hours, does not.
        truth_every_cycle: read the rig's ground truth into every cycle record; None (the
        default): when something uses it (a recorder or the history). Without it the
        records carry no truth and the rig computes none (ask :meth:`truth`).
        reference_ahead: roll the reference world out ahead of the loop on a worker
        thread from the emulation's start (:mod:`app.sim.reference_ahead`: the same
        truths to the last bit, its physics off the loop's core), for free-running runs
        with no push in their schedule and no limb targets set on it after the start
        (a plan's run sets them); the paced engine steps it in its cycle."""
        self.cfg = cfg
        self.dt = cfg.loop.dt
        self.recorder = recorder
        self.schedule = Schedule.from_config(cfg)
        self.body = emulated_body(cfg)
        simulated = rig.simulated if rig is not None else cfg.rig in SIMULATED_RIGS
        with_reference = cfg.experiment.reference and simulated
        if with_reference:
            check_reference_body(cfg, self.body, " (or set experiment.reference: false)")
        self.controller = EmulationController(cfg)
        # The rig last: a hardware rig opens its arm session here, whose lease runs out
        # when the host goes quiet, so the slow construction (the compiled cycle, the
        # models) is done before it, not between its HELLO and the first cycle.
        self.rig = rig if rig is not None else make_rig(cfg)
        self.reference = None
        self._reference_ahead = reference_ahead and math.isinf(self.schedule.pulse_start_s)
        self._ahead: ReferenceAhead | None = None
        if with_reference:
            from app.sim.reference import ReferenceWorld

            self.reference = ReferenceWorld(
                cfg, self.body.extra_mass_kg, self.body.extra_inertia_diag
            )
        self.events: list[Event] = []
        self.history = History()
        self.keep_history = keep_history
        self.truth_every_cycle = (
            recorder is not None or keep_history if truth_every_cycle is None else truth_every_cycle
        )
        self._tare: list[np.ndarray] = []
        self.cycle = 0
        """Control cycles stepped since start."""
        self.t_s = self.schedule.t_begin
        self._started = False
        self._hold_seq = -1
        self._hold_age = 0
        self._pulse_on: bool | None = None
        """Whether the schedule's pulse was on at the last cycle (None: none yet)."""
        self._pulse_to_reference = False
        """The pulse changed since the reference world was last told."""

    # ------------------------------------------------------------------ lifecycle

    def build(self) -> None:
        """Build the world at its start state; safety stays IDLE (the arm holds)."""
        rig = self.rig
        rig.reset(default_start(self.cfg) - self.schedule.launch_drop_m)
        rig.start()
        self.cycle = 0
        self.t_s = self.schedule.t_begin
        self._pulse_on = None  # the reset rig pushes nothing
        q = rig.arm.read().q_rad
        self.controller.hold(q)
        if self.recorder is not None:
            self.recorder.write_params(self.t_s, self.params())
        self._event("start", f"experiment {self.cfg.experiment.name} built (safety IDLE)")
        self._started = True

    def start(self) -> None:
        """Build the world and run at once (IDLE -> ARMED -> RUNNING): headless runs."""
        self.build()
        self.go()

    def go(self, who: str = "") -> None:
        """Run a built world (IDLE -> ARMED -> RUNNING), e.g. when a plan's begin arrives."""
        sup = self.controller.safety
        sup.arm(self.t_s, who)
        sup.start(self.t_s, who)
        self.drain_safety_events()

    def hold_check(self) -> bool:
        """A cycle without stepping the world or commanding the arm: read the rig and run
        every safety check. Returns whether the checks passed.

        A simulated world does not move here, so its sensor sends nothing new: staleness
        is only checked on hardware, where the sensor streams in every state, once its
        first sample arrived (Start is refused until then)."""
        rig, sup = self.rig, self.controller.safety
        arm = rig.arm.read()
        ws = rig.sensor.read()
        health = rig.health()
        if ws is None:  # none yet (a simulated world makes its first on its first step)
            wrench, seq, status = np.zeros(6), -1, 0
        else:
            wrench, seq, status = ws.wrench_S, ws.seq, ws.status
        if rig.simulated or seq != self._hold_seq or seq == -1:
            self._hold_age = 0
        else:
            self._hold_age += 1
        self._hold_seq = seq
        if health.arm_link_fault is not None:
            sup.fault(self.t_s, health.arm_link_fault)
        p_W_F = self.controller.poses(arm.q_rad).T_W_F.p
        inputs = SafetyInputs(
            wrench_S=wrench,
            sample_age_cycles=self._hold_age,
            lost_fraction=health.ft_lost_fraction,
            sensor_status=status or health.ft_status,  # a fault between cycles counts
            # In FAULT the arm is braked on purpose: its latched bits clear at the Reset's
            # release, its live ones (hardware E-STOP) block the acknowledgement there.
            arm_status=0 if sup.state.name == "FAULT" else arm.status,
            q_arm_rad=arm.q_rad,
            p_flange_W=p_W_F,
            tip_speed_cmd_m_s=0.0,
            qd_cmd_rad_s=_ZERO7,
            command_acked=True,  # no command goes out outside RUNNING
        )
        sup.check(self.t_s, inputs)
        self.drain_safety_events()
        return sup.violation is None

    def log_event(self, kind: str, message: str, **data: object) -> Event:
        """Record an event (operator action, console notice) in the session and its log."""
        return self._event(kind, message, **data)

    def params(self) -> dict[str, Any]:
        p = self.controller.params
        return {
            "m": p.m.tolist(),
            "K": p.K.tolist(),
            "C": p.C.tolist(),
            "discretization": self.controller.admittance.discretization,
            "gravity_m_s2": self.controller.gravity_m_s2,
            "emulated_mass_kg": self.body.mass_kg,
        }

    def _event(self, kind: str, message: str, **data: object) -> Event:
        ev = Event(self.t_s, kind, message, dict(data))
        self.events.append(ev)
        if self.recorder is not None:
            self.recorder.write_event(ev)
        return ev

    def drain_safety_events(self) -> None:
        """Move the safety supervisor's transitions into the session events and the log."""
        for ev in self.controller.safety.drain_events():
            self.events.append(ev)
            if self.recorder is not None:
                self.recorder.write_event(ev)

    @property
    def done(self) -> bool:
        return self.schedule.phase(self.t_s) == "done"

    # ------------------------------------------------------------------ one cycle

    def _phase_inputs(self, t: float, q: np.ndarray, raw: np.ndarray) -> None:
        sch, ctl = self.schedule, self.controller
        phase = sch.phase(t)
        if phase == "settle":
            if sch.in_tare_window(t):
                self._tare.append(raw)
            return
        if ctl.mode == "hold" and self._tare and self.cfg.controller.compensation.tare_at_start:
            bias = ctl.tare(q, np.array(self._tare))
            self._event("info", "sensor tared", bias_S=[round(float(b), 6) for b in bias])
            self._tare = []
        if phase == "launch":
            ctl.prescribe(sch.launch_twist(t))
        elif phase == "emulate" and ctl.mode != "emulate":
            ctl.prescribe(sch.twist0_W)
            ctl.emulate()
            self._launch_reference()
            self._event("experiment", "emulation started", twist0_W=sch.twist0_W.tolist())

    def _launch_reference(self) -> None:
        if self.reference is None:
            return
        truth = self.rig.truth()
        if truth is None:
            raise EmulatorError("the reference world needs a simulated rig's ground truth")
        robot = truth.robot
        self.reference.reset(robot.p_B_W, robot.quat_W_B, self.schedule.twist0_W, None)
        if self._reference_ahead:
            from app.sim.reference_ahead import ReferenceAhead

            self.close_reference_ahead()
            self._ahead = ReferenceAhead(self.reference, self.dt)

    def close_reference_ahead(self) -> None:
        """Stop the reference world's worker thread, if one runs (reference_ahead)."""
        if self._ahead is not None:
            self._ahead.close()
            self._ahead = None

    def step(self) -> CycleRecord:
        """Run one control cycle and advance the rig (and reference world) by dt."""
        t, raw, arm, out, truth, ref = self._cycle()
        sup = self.controller.safety
        rec = CycleRecord(
            t_s=t,
            wrench_raw_S=raw,
            wrench_comp_B_W=out.wrench_comp_B_W,
            q_arm_rad=arm.q_rad,
            qd_arm_rad_s=arm.qd_rad_s,
            qd_cmd_rad_s=out.qd_cmd_rad_s,
            p_tip_W=out.T_W_B.p,
            quat_W_tip=out.quat_W_B,
            dx=out.dx,
            v=out.v_W,
            twist_cmd_W=out.twist_cmd_W,
            safety_state=sup.state.name,
            safety_reason=sup.reason,
            truth=truth.robot if truth else None,
            reference=ref,
            q_arm_true_rad=truth.q_arm_rad if truth else None,
            extra=out.extra,
        )
        if self.recorder is not None:
            self.recorder.write_cycle(rec)
        if self.keep_history:
            self.history.add(rec)
        self._next_cycle()
        return rec

    def step_unrecorded(self) -> tuple[float, np.ndarray]:
        """The cycle :meth:`step` runs, without building its record, for a session that
        neither logs, keeps nor reads the truth of its cycles (a plan preview's free run,
        which tapes the rig itself) -> (cycle time [s], raw F/T wrench (6,) [N, N m]).
        Nor does it run what only a record would carry (the passivity observer's readout,
        outside mode 'passivity')."""
        if self.recorder is not None or self.keep_history or self.truth_every_cycle:
            raise EmulatorError(
                "step_unrecorded: this session logs, keeps or reads the truth of its "
                "cycles; run step()"
            )
        t, raw, *_ = self._cycle(observe=False)
        self._next_cycle()
        return t, raw

    def _cycle(
        self, observe: bool = True
    ) -> tuple[float, np.ndarray, ArmState, ControllerOutput, RigTruth | None, BodyTruth | None]:
        """One control cycle: inputs, controller, command, the rig (and reference world)
        advanced by dt -> (t [s], raw wrench, arm state, controller output, rig truth,
        reference truth). observe: the controller's telemetry-only passivity observer
        (:meth:`EmulationController.update`; a cycle without a record needs none)."""
        if not self._started:
            self.start()
        t = self.t_s
        arm = self.rig.arm.read()
        ws = self.rig.sensor.read()
        raw = ws.wrench_S if ws is not None else np.full(6, np.nan)
        self._phase_inputs(t, arm.q_rad, raw)
        sch = self.schedule
        pulse_on = sch.pulse_start_s <= t < sch.pulse_end_s
        if pulse_on != self._pulse_on:  # the rigs and the controller hold it until changed
            self._pulse_on = pulse_on
            self._pulse_to_reference = True
            pulse = sch.pulse(t)
            if not self.rig.apply_external_wrench_W(pulse):
                self.controller.external_W = pulse
        out = self.controller.update(arm, ws, self.rig.health(), t, observe)
        self.rig.arm.command(out.qd_cmd_rad_s)
        self.drain_safety_events()
        self.rig.advance(self.dt)
        truth = self.rig.truth() if self.truth_every_cycle else None
        ref = None
        if self._ahead is not None and self.controller.mode == "emulate":
            ref = self._ahead.next()  # no push in the schedule: nothing to tell it
        elif self.reference is not None and self.controller.mode == "emulate":
            if self._pulse_to_reference:  # the pulse as it has been since it changed
                self.reference.apply_external_wrench_W(sch.pulse(t))
                self._pulse_to_reference = False
            self.reference.step(self.dt)
            ref = self.reference.truth()
        return t, raw, arm, out, truth, ref

    def _next_cycle(self) -> None:
        self.cycle += 1
        self.t_s = self.schedule.t_begin + self.cycle * self.dt

    def finish(self, reason: str = "experiment finished") -> None:
        """Stop the arm and close the safety supervisor's run."""
        self.rig.arm.stop()
        self.close_reference_ahead()
        sup = self.controller.safety
        if sup.state.name in ("ARMED", "RUNNING", "PAUSED"):
            sup.stop(self.t_s, reason)
        self.drain_safety_events()
        self._event("stop", reason)

    def config_yaml(self) -> str:
        return to_yaml(self.cfg)
