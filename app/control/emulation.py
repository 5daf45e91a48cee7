r"""The emulation controller: input wrench -> virtual step -> tracking -> safety, one cycle.

Pure composition of the control math (no I/O, no clock, no simulator): it sees only what
hardware gives, the arm's joint state and the raw F/T wrench, and returns joint velocity
commands. Each stage is a small piece tested alone:

1. input wrench (:func:`~app.control.wrench.contact_wrench_B_W`): raw wrench in S ->
   compensated contact wrench at B in W;
2. virtual step (:class:`~app.control.virtual_body.VirtualBody`): hold, prescribed twist
   or eq. (1)-(3) driven by that wrench;
3. tracking (:class:`~app.control.tracking.Tracker`): commanded tip twist and
   differential IK;

then the safety stage (:class:`~app.control.safety.SafetySupervisor`, with the drivers'
link faults) zeroes the command when anything is wrong.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from app.config import Config
from app.control.admittance import AdmittanceController, AdmittanceParams
from app.control.compiled_cycle import CompiledStages
from app.control.ik import DifferentialIK
from app.control.joint_estimator import JointAccelerationSmoother, smoother_half_width
from app.control.safety import SafetyInputs, SafetyLimits, SafetySupervisor
from app.control.tracking import Tracker, Tracking
from app.control.virtual_body import (
    AdmittanceInput,
    ArmMeasurement,
    Mode,
    PassivityReading,
    VirtualBody,
    checked_mass_bound,
)
from app.control.wrench import G_W, PayloadModel, contact_wrench_B_W, tare
from app.maths.rotations import quat_to_matrix
from app.maths.se3 import SE3
from app.model.astro import LimbStatics, rest_posture_rad
from app.model.limb_gravity import limb_load_gravity_W
from app.model.mount import ArmPoses, MountPoses, mount_from_config, payload_in_sensor_frame
from app.model.pa10 import ArmFrames, PA10Kinematics
from app.types.rig import ArmState, DriverHealth, WrenchSample

_NO_WRENCH = np.full(6, np.nan)
_NO_WRENCH.setflags(write=False)


class ControllerOutput(NamedTuple):
    """What one cycle decided, with everything the telemetry record needs."""

    qd_cmd_rad_s: np.ndarray
    """(7,) joint velocity command after the safety gate [rad/s]."""
    wrench_comp_B_W: np.ndarray
    """(6,) compensated contact wrench at B in W [N, N m]."""
    poses: ArmPoses
    """Measured flange, sensor and base poses from forward kinematics."""
    quat_W_B: np.ndarray
    """(4,) orientation of B in W (w, x, y, z), w >= 0: ``T_W_B.quat()``, ready."""
    dx: np.ndarray
    """(6,) virtual displacement of eq. (1) [m, rad]."""
    v_W: np.ndarray
    """(6,) virtual twist in W [m/s, rad/s]."""
    twist_cmd_W: np.ndarray
    """(6,) tip twist sent to IK [m/s, rad/s]."""
    ok: bool
    """False when safety zeroed the command."""
    passivity: PassivityReading | None
    """Passivity observer readout (None outside emulation)."""

    @property
    def T_W_B(self) -> SE3:
        """Measured pose of B (the tracked tip)."""
        return self.poses.T_W_B

    @property
    def T_W_F(self) -> SE3:
        """Measured flange pose."""
        return self.poses.T_W_F

    @property
    def extra(self) -> dict[str, float]:
        """The observer's scalars for the telemetry record ({} outside emulation)."""
        return self.passivity.as_extra() if self.passivity is not None else {}


def joint_estimator_from_config(
    cfg: Config, compiled: bool = False
) -> JointAccelerationSmoother | None:
    """The arm's joint accelerations at the F/T sample's age, for the angular part of the
    inertial compensation with the force predictor (None otherwise): a window of half-width
    :func:`~app.control.joint_estimator.smoother_half_width` of the sensor delay.
    compiled: the smoother's compiled update."""
    if cfg.controller.delay_compensation.mode != "predictor" or not (
        cfg.controller.compensation.inertial
    ):
        return None
    delay_steps = int(round(cfg.sensor.delay_s / cfg.loop.dt))
    return JointAccelerationSmoother(
        cfg.loop.dt, smoother_half_width(delay_steps), compiled=compiled
    )


def tip_estimator_from_config(
    cfg: Config, compiled: bool = False
) -> JointAccelerationSmoother | None:
    """B's acceleration in W at the F/T sample's age for the force predictor (None in other
    modes): the same smoother over B's measured position, so the acceleration is the
    position's own second derivative (J qdd alone misses J' qd, ~v^2 / 0.5 m: 0.03 m/s^2 at
    0.13 m/s, a steady 0.15 N on the payload's inertial force). None too with the sensor's
    accelerometer sampled with each wrench (``sensor.accelerometer``), which gives it there.
    compiled: as :func:`joint_estimator_from_config`."""
    if cfg.controller.delay_compensation.mode != "predictor" or cfg.sensor.accelerometer.enabled:
        return None
    delay_steps = int(round(cfg.sensor.delay_s / cfg.loop.dt))
    return JointAccelerationSmoother(
        cfg.loop.dt, smoother_half_width(delay_steps), size=3, compiled=compiled
    )


class EmulationController:
    """Input wrench, virtual body (eq. 1-3), tracking IK and the safety gate."""

    def __init__(
        self, cfg: Config, safety: SafetySupervisor | None = None, compiled: bool = True
    ) -> None:
        """compiled: run the stages' compiled kernels (:mod:`app.control.kernels`, pinned
        to the reference maths to 1e-12); False runs the Python reference itself."""
        self.cfg = cfg
        self.compiled = compiled
        self.dt = cfg.loop.dt
        self.kin = PA10Kinematics.from_config(cfg.arm)
        self.mount = mount_from_config(cfg)
        self.safety = safety or SafetySupervisor(SafetyLimits.from_config(cfg), compiled)
        self.payload = self.payload_model(cfg)
        self._com_rest_S = self.payload.com_S.copy()
        self._posture: np.ndarray | None = None
        self._limbs = LimbStatics(cfg.robot)
        """The limbs' sag and CoM shift (constants computed once: set_limb_posture)."""
        self._limb_gravity_W = limb_load_gravity_W(cfg)
        params = AdmittanceParams(
            m=np.asarray(cfg.controller.m, float),
            K=np.asarray(cfg.controller.K, float),
            C=np.asarray(cfg.controller.C, float),
        )
        admittance = AdmittanceController(
            params,
            self.dt,
            cfg.controller.discretization,
            rotation=cfg.controller.rotation,
            compiled=compiled,
        )
        inputs = AdmittanceInput(cfg, self.payload, params.m, compiled)
        bound = checked_mass_bound(cfg, self.payload.mass_kg)
        self.virtual = VirtualBody(admittance, inputs, cfg.controller.ramp_time_s, bound)
        self.tracker = Tracker.from_config(cfg, self.mount.T_F_B)
        self.estimator = joint_estimator_from_config(cfg, compiled)
        """Joint accelerations at the F/T sample's age (predictor with inertial compensation;
        None otherwise)."""
        self.tip_estimator = tip_estimator_from_config(cfg, compiled)
        """B's acceleration in W at the F/T sample's age for the force predictor."""
        self.accelerometer = cfg.sensor.accelerometer.enabled
        """B's acceleration from the F/T sample's accelerometer (``sensor.accelerometer``)."""
        self._stages = CompiledStages(self.kin, self.mount, self.tracker) if compiled else None
        self._last_seq = -1
        self._age = 0

    # ------------------------------------------------------------------ set-up

    @staticmethod
    def payload_model(cfg: Config) -> PayloadModel:
        """The payload compensation starts from (bias zero until the tare)."""
        mass, com_S = payload_in_sensor_frame(cfg)
        return PayloadModel(mass_kg=mass, com_S=com_S, bias_S=np.zeros(6))

    def poses(self, q: np.ndarray) -> MountPoses:
        """Flange, sensor and base poses in W from the arm's joint angles q (7,) [rad]."""
        return self.mount.poses(self.kin.fk(q))

    def tare(self, q: np.ndarray, raw_samples_S: np.ndarray) -> np.ndarray:
        """Software bias from still samples (payload weight known); returns bias_S."""
        bias = tare(np.atleast_2d(raw_samples_S), self.poses(q).T_W_S.R, self.payload, G_W)
        self.set_bias(bias)
        return bias

    def set_bias(self, bias_S: np.ndarray) -> None:
        p = self.payload
        self.payload = PayloadModel(p.mass_kg, p.com_S, np.asarray(bias_S, float))

    def set_limb_posture(self, q_limbs_rad: np.ndarray) -> None:
        r"""Move the compensated payload's centre of mass with ASTRO's limbs, commanded to
        joint targets q_limbs_rad (3 n_limbs,) [rad]: the rest value (model or calibrated)
        plus the model's shift from the rest posture. Without it a moved limb leaves a
        weight torque in the wrench that tilts the emulated body.

        The limbs sag on the testbed by a posture-dependent amount
        (:func:`~app.model.astro.sagged_posture_rad`, in the gravity direction of the pose
        the arm holds) under the gravity their servos leave them
        (:func:`~app.model.limb_gravity.limb_load_gravity_W`: the emulated one with
        ``robot.limbs.gravity_compensation``, else the lab's 1 g, ~1.5 deg at the hip
        pitch). The CoM is taken at the sagged posture; a CoM off vertically by delta
        leaves :math:`m_p g \delta \sin\theta` of torque at tilt theta, a spring or an
        anti-spring on the emulated body's attitude. A calibrated CoM already holds the
        sag at rest: only its change is added then.
        """
        q = np.asarray(q_limbs_rad, dtype=float)
        if self._posture is not None and np.array_equal(q, self._posture):
            return
        self._posture = q.copy()
        limbs = self._limbs
        g_B = quat_to_matrix(self.virtual.state.quat_W).T @ self._limb_gravity_W
        shift_B = limbs.com_shift_B(limbs.sagged_rad(q, g_B))
        if self.cfg.controller.compensation.payload_com_S_m is not None:
            rest = rest_posture_rad(self.cfg.robot)
            shift_B = shift_B - limbs.com_shift_B(limbs.sagged_rad(rest, g_B))
        shift_S = self.mount.T_F_S.R.T @ (self.mount.T_F_B.R @ shift_B)
        p = self.payload
        self.payload = PayloadModel(p.mass_kg, self._com_rest_S + shift_S, p.bias_S)

    # ------------------------------------------------------------------ the stages' knobs

    @property
    def mode(self) -> Mode:
        return self.virtual.mode

    @property
    def admittance(self) -> AdmittanceController:
        return self.virtual.admittance

    @property
    def params(self) -> AdmittanceParams:
        """The admittance parameters in force (the target of a running ramp)."""
        return self.virtual.params

    @property
    def ik(self) -> DifferentialIK:
        return self.tracker.ik

    @property
    def gravity_m_s2(self) -> float:
        """Emulated gravity [m/s^2]."""
        return self.virtual.inputs.gravity_m_s2

    @gravity_m_s2.setter
    def gravity_m_s2(self, g: float) -> None:
        self.virtual.inputs.gravity_m_s2 = g

    @property
    def external_W(self) -> np.ndarray:
        """Extra input wrench of eq. (1) in W [N, N m] (experiment inputs, force pulses)."""
        return self.virtual.inputs.external_W

    @external_W.setter
    def external_W(self, wrench_W: np.ndarray) -> None:
        self.virtual.inputs.external_W = np.asarray(wrench_W, dtype=float)

    # ------------------------------------------------------------------ modes

    def hold(self, q: np.ndarray) -> None:
        """Hold the current measured pose of B."""
        self.virtual.hold(self.poses(q).T_W_B)

    def prescribe(self, twist_W: np.ndarray) -> None:
        """Move the virtual body with this twist from now on (launch ramp)."""
        self.virtual.prescribe(twist_W)

    def emulate(self) -> None:
        """Hand the virtual body to eq. (1) with its current pose and twist."""
        self.virtual.emulate()

    def set_params(self, params: AdmittanceParams, ramp_time_s: float | None = None) -> None:
        """Change m, K, C: validated now (a refusal raises ControllerError), ramped after."""
        self.virtual.set_params(params, ramp_time_s)

    # ------------------------------------------------------------------ one cycle

    def _check_safety(
        self,
        t_s: float,
        arm: ArmState,
        wrench: WrenchSample | None,
        raw_S: np.ndarray,
        health: DriverHealth,
        p_W_F: np.ndarray,
        tracking: Tracking,
    ) -> bool:
        """The safety stage: the drivers' faults (an F/T status fault since the last cycle
        counts even if the latest sample is healthy; an arm-link fault faults by its name),
        then the supervisor's checks of this cycle's inputs and command."""
        if health.arm_link_fault is not None and self.safety.state.name != "FAULT":
            self.safety.fault(t_s, health.arm_link_fault)
        inputs = SafetyInputs(  # by position (built every cycle: a third of the keywords' cost)
            raw_S,  # wrench_S
            self._sample_age(wrench.seq if wrench is not None else -1),  # sample_age_cycles
            health.ft_lost_fraction,  # lost_fraction
            (wrench.status if wrench is not None else 0) or health.ft_status,  # sensor_status
            arm.status,  # arm_status
            arm.q_rad,  # q_arm_rad
            p_W_F,  # p_flange_W
            math.hypot(*tracking.twist_cmd_W[:3].tolist()),  # tip_speed_cmd_m_s
            tracking.ik.qd,  # qd_cmd_rad_s
            health.arm_command_acked,  # command_acked
        )
        return self.safety.check(t_s, inputs)

    def _sample_age(self, seq: int) -> int:
        """Cycles since a sample with a new sequence number arrived."""
        if seq != self._last_seq:
            self._last_seq = seq
            self._age = 0
        else:
            self._age += 1
        return self._age

    def _measurement(
        self,
        arm: ArmState,
        frames: ArmFrames | None,
        poses: ArmPoses,
        qdd: np.ndarray | None,
        J_B_W: np.ndarray | None = None,
        accel_S: np.ndarray | None = None,
    ) -> ArmMeasurement:
        """The arm's measurement for the virtual stage (B's acceleration added: the F/T
        sample's accelerometer reading accel_S [m/s^2] in S, else the encoder smoother's;
        frames None: J_B_W, B's Jacobian, computed by the compiled front end)."""
        if accel_S is not None and self.accelerometer:
            a_tip: np.ndarray | None = poses.T_W_S.R @ accel_S + G_W  # specific force + g
        else:
            est = self.tip_estimator
            a_tip = est.update(poses.p_W_B, arm.sample_time_s) if est is not None else None
        return ArmMeasurement(frames, poses, arm.qd_rad_s, qdd, a_tip, J_B_W)

    def update(
        self,
        arm: ArmState,
        wrench: WrenchSample | None,
        health: DriverHealth,
        t_s: float,
        observe: bool = True,
    ) -> ControllerOutput:
        """One control cycle from the measured joint state and the latest F/T sample.

        wrench None (no sample yet) reads as NaN: the safety gate faults on it. health:
        the drivers' link accounting (a simulated rig loses nothing). t_s: cycle time [s].
        observe: run the passivity observer for its readout (telemetry; False: only in
        mode 'passivity', where it feeds the controller, and ``passivity`` None).
        """
        raw = wrench.wrench_S if wrench is not None else _NO_WRENCH
        qdd = (
            self.estimator.update(arm.q_rad, arm.sample_time_s)
            if self.estimator is not None
            else None
        )
        accel_S = wrench.accel_S if wrench is not None else None
        stages = self._stages
        if stages is not None:
            front = stages.front(arm.q_rad, raw, self.payload)
            poses: ArmPoses = front
            w_B = front.wrench_B_W
            meas = self._measurement(arm, None, poses, qdd, front.J_B_W, accel_S)
            virtual = self.virtual.step(w_B, meas, observe)
            tracking = stages.track(arm.q_rad, front, virtual)
            quat_W_B = front.quat_W_B
        else:
            frames = self.kin.chain(arm.q_rad)
            poses = self.mount.poses(frames.T_W_F)
            w_B = contact_wrench_B_W(raw, poses.T_W_S, poses.T_W_B, self.payload)
            meas = self._measurement(arm, frames, poses, qdd, None, accel_S)
            virtual = self.virtual.step(w_B, meas, observe)
            tracking = self.tracker.track(arm.q_rad, frames, virtual, poses.T_W_B)
            quat_W_B = poses.T_W_B.quat()
        ok = self._check_safety(t_s, arm, wrench, raw, health, poses.p_W_F, tracking)
        return ControllerOutput(  # by position, as SafetyInputs
            self.safety.gate(tracking.ik.qd),  # qd_cmd_rad_s
            w_B,  # wrench_comp_B_W
            poses,
            quat_W_B,
            virtual.dx,
            virtual.twist_W,  # v_W
            tracking.twist_cmd_W,
            ok,
            virtual.passivity,
        )
