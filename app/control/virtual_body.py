r"""The controller's middle stage: the virtual body of eq. (1) and its input wrench.

Each cycle :class:`VirtualBody` moves by one step in one of three modes:

- ``hold``: it stays where it was put (the measured pose of B: settling, taring, paused);
- ``prescribed``: it moves with a given twist (the launch ramp that brings the robot to
  its landing velocity without an inertial force spike);
- ``emulate``: eq. (1)-(3), :class:`~app.control.admittance.AdmittanceController` driven
  by the total input wrench q that :class:`AdmittanceInput` assembles from the measured
  contact wrench:

.. math:: q = w_{B} \;(\text{or } w_{pc},\ \hat w_{pred}) + w_{ext}
          + w_{inertial} - m_e g\,\hat z

(passivity controller or force predictor over the loop delay, experiment inputs such as
force pulses, the payload's inertial force when enabled, the emulated weight). The
inertial force is the payload's at the instant of the wrench it is added to, from the
arm's measured motion (:mod:`app.control.inertial`).

**Moving limbs: eq. (1) integrates B's motion, and that is exact (translation).** Let the
payload (mass :math:`m_p`: base and limbs) hang on the sensor at B, its CoM at
:math:`p_B + c` (:math:`c` moves only with the limbs, B not rotating), the table push
:math:`F_c`. The compensated sensor force (weight removed, no inertial term) is what
acts on the payload besides its weight, minus its inertial force:

.. math:: w = F_c - m_p (\ddot p_B + \ddot c).

The free body the emulation stands for has mass :math:`M` (``emulated_body``: the
payload plus the virtual mass at B, :math:`M = m + m_p`) in gravity :math:`g_e`; its CoM
:math:`p_B + (m_p/M) c` obeys :math:`M \ddot p_{CoM} = F_c + M g_e`, so its base moves by

.. math:: M \ddot p_B = F_c + M g_e - m_p \ddot c

(the limbs' reaction). Eq. (1) with :math:`q = w + M g_e` (the emulated weight) and the
arm tracking B, :math:`m \ddot p_B = F_c - m_p \ddot p_B - m_p \ddot c + M g_e`, is the
same equation: the admittance state is B, not the CoM, and the limbs' reaction needs no
term of its own; it reaches eq. (1) through the sensor. With inertial compensation
(:math:`+ m_p \ddot p_B`, :math:`M = m`) likewise. Over a limb motion from rest to rest
in free flight, :math:`\Delta p_B = -(m_p/M) \Delta c` (momentum conservation). What this
needs of the plant is a sensor whose samples carry the impulse the limbs really exchanged:
the simulated testbed reports each cycle's mean (:mod:`app.sim.testbed`), and a real
sensor's anti-aliasing filter does the same. What it does not give: limbs that sag under
the testbed's 1 g by a posture-dependent amount (:func:`app.model.astro.sagged_posture_rad`)
have their feet moved relative to B (a geometric offset, not a momentum error) and the
CoM the weight compensation must use moved
(:meth:`app.control.emulation.EmulationController.set_limb_posture`); ASTRO's servos cancel
that sag by default (:mod:`app.sim.limb_gravity`, ``robot.limbs.gravity_compensation``).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np

from app.config import Config
from app.control.admittance import (
    AdmittanceController,
    AdmittanceParams,
    check_stable,
    ramp_params,
)
from app.control.delay_compensation import (
    ForcePredictor,
    PassivityController,
    predictor_lead_s,
    predictor_noise_floor_N,
)
from app.control.inertial import InertialCompensation
from app.control.joint_estimator import smoother_half_width
from app.control.mass_stability import MassBound, check_masses, mass_bound
from app.control.wrench import PayloadModel
from app.maths import rotations as rot
from app.maths.se3 import SE3
from app.model.emulated import emulated_body
from app.model.mount import ArmPoses
from app.model.pa10 import ArmFrames, PA10Kinematics

Mode = Literal["hold", "prescribed", "emulate"]
RAMP_REDISCRETIZE_CYCLES = 10
"""A parameter ramp re-discretizes eq. (1) every this many cycles (and at its end)."""


class ArmMeasurement(NamedTuple):
    """What the arm's joints say this cycle, through forward kinematics."""

    frames: ArmFrames | None
    """Frames 0..7 of the arm in W (None: J_B_W is given)."""
    poses: ArmPoses
    """Flange, sensor and base poses in W."""
    qd_rad_s: np.ndarray
    """(7,) joint velocities [rad/s] (measured, or the joint-state estimator's)."""
    qdd_rad_s2: np.ndarray | None = None
    """(7,) joint accelerations at the F/T sample's age [rad/s^2]
    (:class:`~app.control.joint_estimator.JointAccelerationSmoother`; None: the predictor
    differences the measured tip velocity)."""
    a_tip_W: np.ndarray | None = None
    """(3,) B's acceleration in W at the F/T sample's age [m/s^2] (the smoother over B's
    measured position; None: J qdd, or the predictor differences the tip velocity)."""
    J_B_W: np.ndarray | None = None
    """(6, 7) geometric Jacobian of B in W [m/rad; 1] (the compiled front end's); None:
    computed from ``frames`` when stage 2 needs it (:meth:`jacobian_B`)."""

    def jacobian_B(self) -> np.ndarray:
        """(6, 7) geometric Jacobian of B in W: the given one, else one pass over
        ``frames`` (stage 2 calls it once per cycle)."""
        if self.J_B_W is not None:
            return self.J_B_W
        assert self.frames is not None, "ArmMeasurement needs frames or J_B_W"
        return PA10Kinematics.jacobian_from_chain(self.frames, self.poses.p_W_B)


class PassivityReading(NamedTuple):
    """The passivity observer after a step of emulation."""

    net_J: float
    """Net energy the loop has generated so far [J]."""
    model_energy_J: float
    """Energy stored in the virtual model before the step [J]."""
    beta_1_s: float
    """Damper rate of the passivity controller this step [1/s] (0 when it is off)."""

    def as_extra(self) -> dict[str, float]:
        """The scalars under the names the telemetry records carry."""
        return {
            "passivity_net_J": self.net_J,
            "model_energy_J": self.model_energy_J,
            "pc_beta_1_s": self.beta_1_s,
        }


class VirtualStep(NamedTuple):
    """The virtual body after one cycle (the arrays are fresh: safe to keep)."""

    p_W: np.ndarray
    """(3,) position of the virtual body's origin in W [m]."""
    quat_W: np.ndarray
    """(4,) orientation in W (w, x, y, z)."""
    twist_W: np.ndarray
    """(6,) twist in W [m/s, rad/s]."""
    dx: np.ndarray
    """(6,) displacement of eq. (1) [m, rad rotation vector]."""
    accel_W: np.ndarray
    """(6,) acceleration over this step [m/s^2, rad/s^2] (zero outside emulation)."""
    passivity: PassivityReading | None
    """Observer readout (None when no emulation step was taken)."""


class AdmittanceInput:
    """The total input wrench q of eq. (1) from the compensated contact wrench at B."""

    def __init__(
        self, cfg: Config, payload: PayloadModel, m: np.ndarray, compiled: bool = False
    ) -> None:
        """payload: mass and CoM below the sensor (inertial term, predictor).
        m: (6,) virtual mass/inertia of eq. (1) (the passivity controller's damper).
        compiled: the passivity controller's and the force predictor's compiled steps."""
        self.dt = cfg.loop.dt
        dc = cfg.controller.delay_compensation
        delay_s = (
            dc.delay_s
            if dc.delay_s is not None
            else cfg.sensor.delay_s + cfg.controller.command_latency_s
        )
        self.delay_steps = int(round(delay_s / self.dt))
        self.compensate_delay = dc.mode == "passivity"
        self.pc = PassivityController(
            self.dt, m, self.delay_steps, dc.threshold_J, compiled=compiled
        )
        """Passivity observer (always) and controller (when compensate_delay)."""
        sensor_delay_steps = int(round(cfg.sensor.delay_s / self.dt))
        body_mass_kg = emulated_body(cfg).mass_kg
        self.predictor = (
            ForcePredictor(
                self.dt,
                payload.mass_kg,
                sensor_delay_steps,
                dc.window_cycles,
                accel_age_steps=tip_acceleration_age_steps(cfg),
                # the accelerometer's F_c = F_m + m_p a is as clean as F_m: regressed itself
                body_mass_kg=None if cfg.sensor.accelerometer.enabled else body_mass_kg,
                noise_floor_N=predictor_noise_floor_N(cfg),
                compiled=compiled,
                no_pull=body_mass_kg < payload.mass_kg,
            )
            if dc.mode == "predictor"
            else None
        )
        """Contact-force predictor over the loop delay (mode 'predictor')."""
        self.predict_ahead_s = predictor_lead_s(cfg)
        """How far past the virtual body's pose the contact force is predicted [s]."""
        comp = cfg.controller.compensation
        self.own_inertia_kg = (
            payload.mass_kg if self.predictor is not None and not comp.inertial else 0.0
        )
        """Payload mass whose inertia eq. (1) adds itself (the predictor removes the
        sensed one) [kg]."""
        self.inertial = (
            InertialCompensation(
                self.dt,
                payload.mass_kg,
                # the predictor's force is already free of the payload's inertial force
                0 if self.predictor is not None else int(round(cfg.sensor.delay_s / self.dt)),
                comp.accel_window_cycles,
            )
            if comp.inertial
            else None
        )
        """The payload's inertial wrench added back (compensation.inertial)."""
        self.payload_mass_kg = payload.mass_kg
        self.com_S = payload.com_S
        self.emulated_mass_kg = emulated_body(cfg).mass_kg
        self.gravity_m_s2 = cfg.controller.gravity.g_m_s2
        """Emulated gravity [m/s^2] (live-settable)."""
        self.external_W = np.zeros(6)
        """Extra input wrench in W [N, N m] (experiment inputs such as force pulses)."""

    def reset(self, model_energy_J: float) -> None:
        """Emulation starts from a model storing this energy [J]."""
        self.pc.reset(model_energy_J, self.delay_steps)
        if self.predictor is not None:
            self.predictor.reset()
        if self.inertial is not None:
            self.inertial.reset()

    def wrench(
        self,
        wrench_B_W: np.ndarray,
        virtual: VirtualStep,
        model_energy_J: float,
        arm: ArmMeasurement,
        observe: bool = True,
    ) -> tuple[np.ndarray, PassivityReading | None]:
        """(q (6,) [N, N m] at the virtual origin in W, the observer readout).

        virtual: the body before this step (its twist pairs with the wrench in the
        observer). observe: run the passivity observer for its readout (telemetry); False:
        only where it feeds the passivity controller (mode 'passivity'), the readout None.
        """
        w_pc, reading = wrench_B_W, None
        if observe or self.compensate_delay:
            w_pc = self.pc.step(wrench_B_W, virtual.twist_W, model_energy_J)
            reading = PassivityReading(
                self.pc.observer.net(model_energy_J), model_energy_J, self.pc.beta_1_s
            )
        p_W_B = arm.poses.p_W_B
        # One Jacobian of B serves the predictor and the inertial term (v = J qd, a = J qdd).
        J = arm.jacobian_B() if self.predictor is not None or self.inertial is not None else None
        if self.predictor is not None:
            assert J is not None
            v_tip = J[:3].dot(arm.qd_rad_s)  # as J[:3] @ qd (the same BLAS call), cheaper
            a_tip = arm.a_tip_W
            if a_tip is None and arm.qdd_rad_s2 is not None:  # J qdd: J' qd is left out
                a_tip = J[:3].dot(arm.qdd_rad_s2)
            target = virtual.p_W + self.predict_ahead_s * virtual.twist_W[:3]
            w_in = self.predictor.step(wrench_B_W, v_tip, p_W_B, target, a_tip)
        else:
            w_in = w_pc if self.compensate_delay else wrench_B_W
        q_in = w_in + self.external_W
        if self.inertial is not None:
            assert J is not None
            com_rel = arm.poses.T_W_S.apply(self.com_S) - p_W_B
            accel = None  # with the predictor: the acceleration it removed (predictor_accel)
            if self.predictor is not None:
                accel = predictor_accel_W(J, arm)
            w_in = self.inertial.step(J, arm.qd_rad_s, com_rel, accel)
            if self.predictor is not None:
                w_in[:3] = 0.0  # the predictor's force is free of it already
            q_in = q_in + w_in
        q_in[2] -= self.emulated_mass_kg * self.gravity_m_s2
        return q_in, reading


def predictor_accel_W(J_B_W: np.ndarray, arm: ArmMeasurement) -> np.ndarray | None:
    r"""(6,) B's acceleration at the F/T sample's age for the inertial compensation with the
    force predictor [m/s^2, rad/s^2] (None: neither smoother runs).

    Linear: the smoother over B's measured position (``arm.a_tip_W``), the acceleration the
    predictor removed the payload's inertial force with, so the payload's moment about B,
    :math:`r \times m_p a`, is that same force's. Not :math:`J\ddot q`: it misses
    :math:`\dot J\dot q` (0.03 m/s^2 at 0.13 m/s), and that false steady acceleration's
    moment through the payload's CoM 4.5 cm below B (6 mN m on astro_landing) tilted the
    emulated ASTRO 3 deg over its 3 s of free flight (pitch -0.035 rad/s at touchdown,
    -0.0003 with B's own acceleration): an off-centre impact that left it spinning (0.40
    rad/s) and cut the restitution at 2 x the robot's mass by 74 %.
    Angular: :math:`J_\omega\ddot q` from the joint-angle smoother (its
    :math:`\dot J_\omega\dot q` is second order in the joint rates: 2e-5 N m of the
    pitch moment in free flight, measured)."""
    if arm.qdd_rad_s2 is None:
        return None
    accel = J_B_W @ arm.qdd_rad_s2
    if arm.a_tip_W is not None:
        accel[:3] = arm.a_tip_W
    return accel


def tip_acceleration_age_steps(cfg: Config) -> int:
    """Age of B's acceleration the force predictor pairs with a wrench sample [cycles]: the
    sample's own, D, from the accelerometer sampled with it (``sensor.accelerometer``),
    else the encoder smoother's half-width h = max(D, 5)."""
    delay_steps = int(round(cfg.sensor.delay_s / cfg.loop.dt))
    if cfg.sensor.accelerometer.enabled:
        return delay_steps
    return smoother_half_width(delay_steps)


def checked_mass_bound(cfg: Config, payload_mass_kg: float) -> MassBound:
    """The configuration's mass bound, its ``controller.m`` checked against it (a
    ConfigError names the axis and the bound)."""
    bound = mass_bound(cfg, payload_mass_kg)
    check_masses(bound, cfg.controller.m)
    return bound


class VirtualBody:
    """The emulated body's virtual pose and twist, one step per cycle (module docstring)."""

    def __init__(
        self,
        admittance: AdmittanceController,
        inputs: AdmittanceInput,
        ramp_time_s: float,
        bound: MassBound | None = None,
    ) -> None:
        """ramp_time_s: default duration of a live parameter ramp [s]. bound: the least
        stable translational mass (:mod:`app.control.mass_stability`); None: unchecked."""
        self.admittance = admittance
        self.bound = bound
        self.inputs = inputs
        self.dt = admittance.dt
        self.ramp_time_s = ramp_time_s
        self.mode: Mode = "hold"
        self._state = VirtualStep(
            np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6), np.zeros(6), np.zeros(6), None
        )
        self._ramp: tuple[AdmittanceParams, AdmittanceParams, int, int] | None = None

    @property
    def state(self) -> VirtualStep:
        """The body after the latest step (or mode change)."""
        return self._state

    # ------------------------------------------------------------------ modes

    def hold(self, T_W_B: SE3) -> None:
        """Hold this pose (the measured pose of B), at rest."""
        self._state = VirtualStep(
            T_W_B.p.copy(), T_W_B.quat(), np.zeros(6), np.zeros(6), np.zeros(6), None
        )
        self.mode = "hold"

    def prescribe(self, twist_W: np.ndarray) -> None:
        """Move with this twist [m/s, rad/s] from now on (launch ramp)."""
        s = self._state
        twist = np.asarray(twist_W, dtype=float).copy()
        self._state = VirtualStep(s.p_W, s.quat_W, twist, s.dx, np.zeros(6), None)
        self.mode = "prescribed"

    def emulate(self) -> None:
        """Hand the body to eq. (1) with its current pose and twist."""
        s = self._state
        self.admittance.reset(s.p_W, s.quat_W, s.twist_W)
        self.inputs.reset(self.admittance.energy())
        self.mode = "emulate"

    # ------------------------------------------------------------------ parameters

    @property
    def params(self) -> AdmittanceParams:
        """The parameters the body is ramping to (or has)."""
        return self._ramp[1] if self._ramp is not None else self.admittance.params

    def set_params(self, params: AdmittanceParams, ramp_time_s: float | None = None) -> None:
        """Change m, K, C: validated now (a refusal raises ControllerError), ramped after."""
        check_stable(params, self.dt, self.admittance.discretization)
        if self.bound is not None:
            check_masses(self.bound, params.m, live=True)
        ramp_s = self.ramp_time_s if ramp_time_s is None else ramp_time_s
        n = max(int(round(ramp_s / self.dt)), 1)
        self._ramp = (self.admittance.params, params, 0, n)

    def _advance_ramp(self) -> None:
        if self._ramp is None:
            return
        a, b, i, n = self._ramp
        i += 1
        if i % RAMP_REDISCRETIZE_CYCLES == 0 or i >= n:  # smooth enough, cheap enough
            now = ramp_params(a, b, min(i / n, 1.0))
            self.admittance.set_params(now)
            self.inputs.pc.m = [float(x) for x in now.m]  # the damper's energy uses live m
        self._ramp = None if i >= n else (a, b, i, n)

    # ------------------------------------------------------------------ one cycle

    def step(
        self, wrench_B_W: np.ndarray, arm: ArmMeasurement, observe: bool = True
    ) -> VirtualStep:
        """Advance one cycle with the compensated contact wrench at B in W [N, N m].

        A non-finite wrench holds the body where it is (the safety gate faults on it).
        observe: the passivity observer's readout (:meth:`AdmittanceInput.wrench`).
        """
        s = self._state
        if self.mode == "prescribed":
            v = s.twist_W
            quat = rot.quat_mul(rot.quat_exp(v[3:] * self.dt), s.quat_W)
            self._state = VirtualStep(s.p_W + v[:3] * self.dt, quat, v, s.dx, np.zeros(6), None)
        elif self.mode == "emulate" and all(map(math.isfinite, wrench_B_W.tolist())):
            self._advance_ramp()
            adm = self.admittance
            q_in, reading = self.inputs.wrench(wrench_B_W, s, adm.energy(), arm, observe)
            st = adm.step(q_in, self.inputs.own_inertia_kg)
            self._state = VirtualStep(st.p_W, st.quat_W, st.v_W, st.dx, st.accel_W, reading)
        else:  # holding, or no usable wrench: stay, nothing accelerates
            self._state = VirtualStep(s.p_W, s.quat_W, s.twist_W, s.dx, np.zeros(6), None)
        return self._state
