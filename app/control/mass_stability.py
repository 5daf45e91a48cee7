r"""How light a virtual mass the admittance loop can emulate: the inertial-feedback bound.

The F/T sensor reads the payload's own inertial force, ``-m_p a_arm``, ``D`` cycles late;
whatever part of it the compensation does not cancel is fed back into eq. (1). Per
translational axis, in free flight, with the virtual acceleration :math:`a_v(k) = q(k)/m`:

.. math:: m\,a_v = -m_p\, z^{-D} a_{arm} + c,\qquad a_{arm} = P(z)\, a_v

so the closed loop is stable iff every root of :math:`m + m_p Q(z) = 0` lies inside the unit
circle, with the residual :math:`Q` of the compensation scheme:

- ``none`` (``compensation.inertial: false``): :math:`Q = z^{-D} P`;
- ``virtual`` (the former scheme, the virtual body's last acceleration added back):
  :math:`Q = z^{-D} P - z^{-1}`;
- ``measured`` (:mod:`app.control.inertial`): :math:`Q = P\,(z^{-D} - z^{-l} F_e S_w)`,
  the measured acceleration (moving difference over ``w`` cycles, :math:`S_w`, taken
  :math:`l = \max(D - \lfloor (w-1)/2 \rfloor, 0)` cycles back, behind a first-order
  velocity-estimate lag :math:`F_e`) against the one the sensor saw; with the encoders on
  the measured velocity is the difference of angle samples, :math:`(z-1)/(z\,dt)\,x_{arm}`,
  not the servo's instantaneous one;
- ``accelerometer`` (``compensation.inertial`` with ``sensor.accelerometer``): the F/T
  sample carries the payload's acceleration over the same sensor period, so what it removes
  is the inertial force the sample holds, :math:`Q = z^{-D}P - z^{-D}P = 0`: no free-flight
  bound and no contact bound (its noise, 0.005 m/s^2 per axis assumed, is 0.023 N of force
  on astro_landing; the reference world's floor on m still applies). Measured: see the
  README's virtual-mass sweep.
- ``smoothed`` (``compensation.inertial`` with the ``predictor``): the predictor holds the
  sample until it is as old as the encoder smoother's acceleration and removes the payload's
  inertial force with it, so :math:`Q = z^{-h} P - S\,P_x`, with :math:`S` the smoother
  (:func:`smoothed_response`, half-width :math:`h = \max(D, 5)`, it reads the acceleration
  h cycles back) and :math:`P_x` the arm's sampled position per unit virtual acceleration.
  (Without ``compensation.inertial`` the predictor has eq. (1) supply the payload's inertia
  itself, :math:`(m + m_p)\,a_v = -m_p Q a_v`, more stable than ``none``, whose bound is
  kept for it as the conservative one.)

:math:`P` is the arm's tracking of the virtual body (:mod:`app.control.tracking`): the
command :math:`u = v_v^+ + t_{lead} a_v (+ w) + k (x_v^+ - x_{arm})` (``w`` the optional
servo inverse, :class:`app.control.tracking.ServoInverse`) goes out ``L`` cycles late
(``controller.command_latency_s``) to the joint servo
:math:`H(s) = (2\zeta\omega_n s + \omega_n^2)/(s^2 + 2\zeta\omega_n s + \omega_n^2)`
(``arm.servo``, :func:`app.model.servo.servo_natural_frequency`), held over each cycle
(zero-order hold), behind the drive's first-order velocity lag as the command path applies
it, :math:`y_k = y_{k-1} + g\,(u_{k-L} - y_{k-1})`, :math:`g = 1 - e^{-\Delta t/\tau}`
(``arm.servo.velocity_time_constant_s``, :class:`app.sim.arm_interface.ServoCommandPath`).
The virtual body steps exactly (:math:`v^+ = v + a\,dt`, :math:`x^+ = x + (v + v^+)dt/2`).

The bound in the mass ratio :math:`r = m/m_p` is the largest r with a root on or outside
the unit circle (root locus in r, found on a log grid and refined by bisection,
:func:`ratio_bound`). Closed forms it must reproduce: with an ideal arm
(:math:`P = z^{-N}`) and no compensation the roots are :math:`|z| = r^{-1/N}`, stable iff
:math:`m > m_p`; with the ``virtual`` scheme and :math:`N = 2`, :math:`r z^2 - z + 1 = 0`,
stable iff :math:`m > m_p`. This is the inertia-ratio condition of force-feedback
hardware-in-the-loop emulation (F. Aghili, "Hardware-in-the-loop simulation of robots
interacting with their environment", and Aghili & Namvar, "Scaling inertia properties of a
manipulator payload for 0-g emulation of spacecraft", IJRR 28(7), 2009: below the physical
inertia the loop needs what the sensor cannot give without delay), here for the discrete
loop with its delays. Only free flight is modelled: in contact the table adds a
(stabilising) spring, and the delayed contact force is the delay compensation's business.

**The contact bound** (:attr:`MassBound.contact_ratio`, scheme ``smoothed``): in contact the
force predictor extrapolates the contact force over its pairing age with a stiffness
regressed over the last few samples. For an emulated body of at least
:data:`~app.control.delay_compensation.FORCE_GAIN_MIN_MASS_RATIO` payload masses it regresses
the measured force (clean: the sensor's 0.0125 N of noise); lighter, the contact-force
estimate :math:`F_m + m_p \hat a`, which carries the smoother's acceleration error into the
stiffness: the encoders' noise (about 0.5 N at h = 5, 40 times the sensor's) and, with exact
encoders too, its fit over +-h cycles of the contact's fast transients. This is physical:
with the arm tracking, the sensor reads :math:`F_m = F_c\,(1 - m_p/M)`, nothing of the
contact at :math:`M = m_p` and its opposite below, so the contact force is then only in the
arm's acceleration, which the encoders give smoothed over +-h cycles. Its stiffness then
swings from 0 to 45 times the contact's near the turning point of the compression (measured
on astro_landing at 0.75 x the robot's mass: 0 to 234 kN/m against the contact's 5.1 kN/m
in series), and the predicted force with it. Measured with inertial compensation
(restitution against the reference, ``mgemu sweep astro_landing --key mass_ratio``): with
the realistic arm interface within 2.0 % at 2 x the payload's mass (0.6 % with seed 7) and
0.3-0.6 % at 2.2-3 x, but from -44 % to +4 % at 0.8-1.9 x with no trend (-0.9 % at 1 x, yet
-32 % there once the angular inertial term moved by 2e-5 N m) and faults (sensor saturation)
at 0.75 and 0.5 x; with the ideal one (exact encoders, no drive lag) -7.6 % and -30 % at
1.5 and 1 x, faults at 0.75 and 0.5 x. So, with the predictor and inertial compensation, a
mass below the contact bound is refused with the reason, as an unstable one is: the loop
cannot emulate the contact faithfully. It is a bound of the estimator, measured, not a root
locus; ``lead`` mode has none (every run valid down to 0.5 x, restitution too high).
Tried on the realistic interface and not better below 2 x (0.75-1.5 x): a regression window
of 10 or 20 cycles (erratic, -75 % to +18 %; all too high, +18 % to +124 %), the stiffness
held while the window moves slower than 0.02 m/s (-3 % to +57 %, a fault at 0.5 x), capped
at 15 kN/m (valid, +79 % and +167 %: the delay's energy gain comes back), the measured
force's gain from 1.05 m_p on (-29 % at 1.5 x, faults below).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import signal

from app.config import Config
from app.control.delay_compensation import FORCE_GAIN_MIN_MASS_RATIO
from app.control.joint_estimator import (
    MIN_HALF_WIDTH,
    quadratic_acceleration_weights,
    smoother_half_width,
)
from app.errors import ConfigError, ControllerError
from app.model.servo import servo_natural_frequency

Scheme = Literal["none", "virtual", "measured", "smoothed", "accelerometer"]
Poly = np.ndarray
"""Polynomial coefficients in z, highest power first."""
RATIO_GRID = np.geomspace(1e-3, 1e2, 161)
"""Mass ratios m/m_p scanned for the last unstable one [-]."""
BISECTIONS = 40
CONTACT_TOLERANCE = 1e-9
"""Relative slack of the contact bound (a sweep's 2 x m_p lands a rounding below it) [-]."""


@dataclass(frozen=True)
class LoopModel:
    """The inertial-feedback loop of one translational axis (module docstring)."""

    dt: float
    """Control period [s]."""
    sensor_delay_cycles: int
    """D: age of a wrench sample [cycles]."""
    command_latency_cycles: int
    """L: command to servo [cycles]."""
    servo_omega_n_rad_s: float
    """Natural frequency of the joint servo [rad/s]."""
    servo_zeta: float
    """Damping ratio of the joint servo [-]."""
    k_track_1_s: float
    """Tracking gain onto the virtual pose [1/s]."""
    lead_s: float
    """Feed-forward lead on the virtual acceleration [s]."""
    servo_lag_s: float = 0.0
    """Extra first-order velocity lag of the servo [s] (0: none)."""
    servo_feedforward: bool = False
    """The command carries the servo model's inverse (app.control.tracking.ServoInverse)."""
    scheme: Scheme = "measured"
    accel_window_cycles: int = 1
    """w: the measured acceleration's difference window [cycles]."""
    velocity_estimate_lag_s: float = 0.0
    """First-order lag of the measured joint velocity behind the true one [s] (0: exact,
    as the simulated arm reports it; an encoder interface's filter adds one)."""
    velocity_from_angles: bool = False
    """The measured joint velocity is the difference of consecutive angle samples (an
    encoder interface, ``arm.encoders.enabled``), not the servo's instantaneous velocity."""
    smoother_half_width: int = MIN_HALF_WIDTH
    """h of the encoder smoother (scheme ``smoothed``) [cycles]."""

    @staticmethod
    def from_config(cfg: Config, velocity_estimate_lag_s: float | None = None) -> LoopModel:
        """The loop of this configuration (scheme from ``controller.compensation``; the
        lead as :class:`app.control.tracking.Tracker` picks it; the velocity estimate's lag
        that of ``arm.encoders.velocity_filter_hz`` when the encoders are on, unless given).
        """
        from app.control.tracking import Tracker

        dt = cfg.loop.dt
        if velocity_estimate_lag_s is None:
            enc = cfg.arm.encoders
            velocity_estimate_lag_s = (
                1.0 / (2.0 * math.pi * enc.velocity_filter_hz) if enc.enabled else 0.0
            )
        comp = cfg.controller.compensation
        D = int(round(cfg.sensor.delay_s / dt))
        scheme: Scheme = "none"
        if comp.inertial and cfg.sensor.accelerometer.enabled:
            scheme = "accelerometer"
        elif comp.inertial:  # with the predictor, its pairing acceleration is what cancels
            predictor = cfg.controller.delay_compensation.mode == "predictor"
            scheme = "smoothed" if predictor else "measured"
        return LoopModel(
            dt=dt,
            sensor_delay_cycles=D,
            command_latency_cycles=int(round(cfg.controller.command_latency_s / dt)),
            servo_omega_n_rad_s=servo_natural_frequency(cfg),
            servo_zeta=cfg.arm.servo.damping_ratio,
            k_track_1_s=cfg.arm.ik.position_gain_1_s,
            lead_s=Tracker.lead_of(cfg),
            servo_lag_s=cfg.arm.servo.velocity_time_constant_s,
            servo_feedforward=cfg.arm.ik.servo_feedforward,
            scheme=scheme,
            accel_window_cycles=comp.accel_window_cycles,
            velocity_estimate_lag_s=velocity_estimate_lag_s,
            velocity_from_angles=cfg.arm.encoders.enabled,
            smoother_half_width=smoother_half_width(D),
        )


# ---------------------------------------------------------------------- z-domain algebra


def _zpow(n: int) -> Poly:
    """z^n (n >= 0)."""
    return np.r_[1.0, np.zeros(n)]


def _add(a: tuple[Poly, Poly], b: tuple[Poly, Poly]) -> tuple[Poly, Poly]:
    return np.polyadd(np.polymul(a[0], b[1]), np.polymul(b[0], a[1])), np.polymul(a[1], b[1])


def _mul(a: tuple[Poly, Poly], b: tuple[Poly, Poly]) -> tuple[Poly, Poly]:
    return np.polymul(a[0], b[0]), np.polymul(a[1], b[1])


def _delay(n: int) -> tuple[Poly, Poly]:
    """z^{-n}."""
    return np.array([1.0]), _zpow(n)


def _servo_zoh(model: LoopModel) -> tuple[Poly, Poly, Poly]:
    """(Nv, Nx, Dv): velocity Nv/Dv and position Nx/((z-1) Dv) of the servo's ZOH response."""
    w, zeta = model.servo_omega_n_rad_s, model.servo_zeta
    num, den = np.array([2 * zeta * w, w * w]), np.array([1.0, 2 * zeta * w, w * w])
    nv, dv, _ = signal.cont2discrete((num, den), model.dt, method="zoh")
    nx, dx, _ = signal.cont2discrete((num, np.r_[den, 0.0]), model.dt, method="zoh")
    dx_red, rem = np.polydiv(dx, [1.0, -1.0])  # the integrator's pole at z = 1
    if not (np.allclose(rem, 0.0, atol=1e-9) and np.allclose(dx_red, dv, atol=1e-9)):
        raise ValueError("the servo's position response is not its velocity's integral")
    nv, nx = np.ravel(nv), np.ravel(nx)
    if model.servo_lag_s > 0:  # the command path's lag, g z / (z - a) on the setpoint
        a = math.exp(-model.dt / model.servo_lag_s)
        nv, nx = (1.0 - a) * np.r_[nv, 0.0], (1.0 - a) * np.r_[nx, 0.0]
        dv = np.polymul(dv, [1.0, -a])
    return nv, nx, dv


def _command(model: LoopModel) -> tuple[Poly, Poly, Poly]:
    r"""(cmd, loop, ff) of the tracking command: :math:`u = cmd\,D_v z^L / ((z-1)\,loop\,ff)\,a_v`
    (ff the servo inverse's extra pole, [1] without it)."""
    nv, nx, dv = _servo_zoh(model)
    dt, k, lead = model.dt, model.k_track_1_s, model.lead_s
    dvl = np.polymul(dv, _zpow(model.command_latency_cycles))
    zm1 = np.array([1.0, -1.0])
    # u numerator times (z-1)^2: dt z (z-1) + lead (z-1)^2 + k dt^2 z (z+1) / 2
    cmd = np.polyadd(
        np.polyadd(dt * np.polymul([1.0, 0.0], zm1), lead * np.polymul(zm1, zm1)),
        0.5 * k * dt * dt * np.array([1.0, 1.0, 0.0]),
    )
    # (1 + k Gx) (z-1)^2 = (z-1) [ (z-1) dvl + k nx ] / dvl
    loop = np.polyadd(np.polymul(zm1, dvl), k * nx)
    ff = np.array([1.0])
    if model.servo_feedforward:  # + (z-1) / ((z-e) 2 zeta omega) a_v, times (z-1)^2
        w, zeta = model.servo_omega_n_rad_s, model.servo_zeta
        e = math.exp(-w / (2 * zeta) * dt)
        ff_term = np.polymul(np.polymul(zm1, zm1), zm1) / (2 * zeta * w)
        cmd = np.polyadd(np.polymul(cmd, [1.0, -e]), ff_term)
        ff = np.array([1.0, -e])
    return cmd, loop, ff


def arm_response(model: LoopModel) -> tuple[Poly, Poly]:
    r"""P(z) = a_arm / a_v, (num, den): the arm's acceleration per unit virtual acceleration.

    With :math:`G_v = N_v/(D_v z^L)`, :math:`G_x = N_x/((z-1) D_v z^L)` and the command
    :math:`u (1 + k G_x) = (dt\,z/(z-1) + t_{lead} + k\,dt^2 z(z+1)/(2(z-1)^2))\,a_v`, the
    pole at z = 1 cancels against :math:`a_{arm} = (z-1)/(z\,dt)\,G_v u`.
    """
    nv, _, _ = _servo_zoh(model)
    cmd, loop, ff = _command(model)
    # u = cmd dvl / ((z-1) loop ff); a = (z-1)/(z dt) nv/dvl u
    return np.polymul(nv, cmd), np.polymul(model.dt * np.polymul([1.0, 0.0], loop), ff)


def smoothed_response(model: LoopModel) -> tuple[Poly, Poly]:
    r"""S(z) P_x(z), (num, den): the encoder smoother's acceleration
    (:class:`~app.control.joint_estimator.JointAccelerationSmoother`, half-width h) per unit
    virtual acceleration, from the arm's sampled position
    :math:`x_{arm} = G_x u = N_x\,cmd / ((z-1)^2\,loop\,ff)\,a_v`. The smoother's weights
    annihilate lines, so its transfer function :math:`S(z) = z^{-2h}\sum_i w_i z^i` holds the
    factor :math:`(z-1)^2` that cancels the double integrator (exactly, by division)."""
    h = model.smoother_half_width
    _, nx, _ = _servo_zoh(model)
    cmd, loop, ff = _command(model)
    weights = quadratic_acceleration_weights(h, model.dt)
    sg, rem = np.polydiv(weights[::-1], [1.0, -2.0, 1.0])
    if not np.allclose(rem, 0.0, atol=1e-6 * np.max(np.abs(weights))):
        raise ValueError("the smoother's weights do not annihilate lines")
    num = np.polymul(np.polymul(sg, nx), cmd)
    den = np.polymul(np.polymul(_zpow(2 * h), loop), ff)
    return num, den


def residual(model: LoopModel) -> tuple[Poly, Poly]:
    """Q(z) of the module docstring, (num, den)."""
    P = arm_response(model)
    D = model.sensor_delay_cycles
    sensed = _mul(_delay(D), P)
    if model.scheme == "none":
        return sensed
    if model.scheme == "accelerometer":  # the sample's own mean acceleration: nothing left
        return np.array([0.0]), np.array([1.0])
    if model.scheme == "virtual":
        minus_prev = (np.array([-1.0]), _zpow(1))
        return _add(sensed, minus_prev)
    if model.scheme == "smoothed":  # the predictor's pairing: sample held to the smoother's age
        held = _mul(_delay(max(model.smoother_half_width, D)), P)
        paired = smoothed_response(model)
        return _add(held, (-paired[0], paired[1]))
    w = model.accel_window_cycles
    lag = max(D - (w - 1) // 2, 0)
    window = (np.ones(w) / w, _zpow(w - 1))  # (1 + z^-1 + ... + z^-(w-1)) / w
    est: tuple[Poly, Poly] = _mul(_delay(lag), window)
    if model.velocity_estimate_lag_s > 0:
        alpha = math.exp(-model.dt / model.velocity_estimate_lag_s)
        est = _mul(est, (np.array([1.0 - alpha, 0.0]), np.array([1.0, -alpha])))
    if model.velocity_from_angles:  # (x(k) - x(k-1)) / dt = (z-1)/(z dt) x, x = P_x a_v
        _, nx, _ = _servo_zoh(model)
        cmd, loop, ff = _command(model)
        # a = (z-1)/(z dt) v_reported, v_reported = (z-1)/(z dt) x: (z-1)^2 cancels P_x's
        p_est = (np.polymul(nx, cmd), np.polymul(model.dt**2 * _zpow(2), np.polymul(loop, ff)))
    else:
        p_est = P
    measured = _mul(est, p_est)
    return _add(sensed, (-measured[0], measured[1]))


# ---------------------------------------------------------------------- the bound


def spectral_radius(q: tuple[Poly, Poly], ratio: float) -> float:
    """Largest |root| of r den + num = 0, i.e. of m + m_p Q = 0 at r = m / m_p."""
    num, den = q
    poly = np.polyadd(ratio * den, num)
    poly = np.trim_zeros(poly, "f")
    return float(np.max(np.abs(np.roots(poly)))) if len(poly) > 1 else 0.0


def ratio_bound(q: tuple[Poly, Poly]) -> float:
    """Least stable mass ratio m/m_p: above it every root is inside the unit circle (0 when
    the whole grid down to 1e-3 is stable)."""
    rho = np.array([spectral_radius(q, r) for r in RATIO_GRID])
    bad = np.flatnonzero(rho >= 1.0)
    if bad.size == 0:
        return 0.0
    i = int(bad[-1])
    if i == len(RATIO_GRID) - 1:
        return math.inf
    lo, hi = float(RATIO_GRID[i]), float(RATIO_GRID[i + 1])
    for _ in range(BISECTIONS):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if spectral_radius(q, mid) >= 1.0 else (lo, mid)
    return hi


@dataclass(frozen=True)
class MassBound:
    """The bound of one configuration."""

    ratio: float
    """Least stable m / m_p [-]."""
    payload_mass_kg: float
    """m_p [kg]."""
    model: LoopModel
    contact_ratio: float = 0.0
    """Least m / m_p the loop emulates faithfully in contact (module docstring; 0: no
    contact bound) [-]."""

    @property
    def mass_kg(self) -> float:
        """Least stable virtual mass [kg]."""
        return self.ratio * self.payload_mass_kg

    @property
    def contact_mass_kg(self) -> float:
        """Least virtual mass the loop emulates faithfully in contact [kg] (0: no bound)."""
        return self.contact_ratio * self.payload_mass_kg

    def reason(self, m_kg: float, axis: int) -> str | None:
        """Why ``controller.m[axis] = m_kg`` is refused, or None when it is accepted."""
        if m_kg > self.mass_kg:
            if m_kg >= self.contact_mass_kg * (1.0 - CONTACT_TOLERANCE):
                return None
            return (
                f"controller.m[{axis}] = {m_kg:g} kg is too light to emulate in contact: "
                f"with inertial compensation the force predictor needs m >= "
                f"{self.contact_mass_kg:.3g} kg ({self.contact_ratio:g} x the payload's "
                f"{self.payload_mass_kg:.3g} kg); lighter, its contact stiffness is regressed "
                "on the contact-force estimate, whose acceleration error makes the "
                "predicted force swing (app.control.mass_stability; "
                "controller.delay_compensation.mode: lead runs lighter bodies, with the "
                "loop delay's energy gain)"
            )
        mdl = self.model
        how = {
            "none": "without inertial compensation",
            "virtual": "with the virtual body's acceleration added back",
            "measured": "with the measured acceleration added back",
            "smoothed": "with the encoder smoother's acceleration added back",
            "accelerometer": "with the sensor's accelerometer added back",
        }[mdl.scheme]
        return (
            f"controller.m[{axis}] = {m_kg:g} kg is unstable: the loop needs m > "
            f"{self.mass_kg:.3g} kg ({self.ratio:.3g} x the payload's {self.payload_mass_kg:.3g}"
            f" kg) {how}, with {mdl.sensor_delay_cycles} + {mdl.command_latency_cycles} "
            f"cycles of sensor delay + command latency and the servo's natural frequency "
            f"{mdl.servo_omega_n_rad_s:.3g} rad/s (app.control.mass_stability)"
        )


def mass_bound(cfg: Config, payload_mass_kg: float) -> MassBound:
    """The bound on the translational virtual mass of this configuration."""
    model = LoopModel.from_config(cfg)
    contact = FORCE_GAIN_MIN_MASS_RATIO if model.scheme == "smoothed" else 0.0
    return MassBound(_kept_ratio_bound(model), payload_mass_kg, model, contact)


@functools.lru_cache(maxsize=64)
def _kept_ratio_bound(model: LoopModel) -> float:
    """ratio_bound(residual(model)), computed once per loop model (~0.1 s of root finding:
    the previews, executions and sessions of one configuration share it)."""
    return ratio_bound(residual(model))


def check_masses(bound: MassBound, m: np.ndarray | list[float], live: bool = False) -> None:
    """Refuse translational masses m[0:3] at or below the bound: ConfigError (a config,
    exit 2) or, live, ControllerError (the console's slider)."""
    for axis in range(3):
        why = bound.reason(float(m[axis]), axis)
        if why is not None:
            raise (ControllerError if live else ConfigError)(why)
