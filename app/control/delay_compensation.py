r"""Delay compensation for the admittance loop: a force predictor and a passivity controller.

Loop delay (sensor latency, command latency, servo lag) makes a hardware-in-the-loop
contact gain energy: the emulated body feels the contact force late, sinks in too far while
the force rises and is pushed too hard while it falls, so it rebounds faster than it came
in. Two published remedies are implemented, both off by default, pure, explicit ``dt``.

**Force predictor** (:class:`ForcePredictor`, ``mode: predictor``, the one that restores the
restitution on the full testbed). A wrench sample arriving now is the mean contact force over
the sensor period ending ``D = sensor.delay_s`` ago minus the payload's own inertial force
then. The predictor works at one instant :math:`t_p = t - h` (``h = max(D, 5)`` cycles, the
age of the encoder smoother's acceleration, :mod:`app.control.joint_estimator`; the sample is
held ``h - D`` cycles): it removes the payload's inertial force with B's measured
acceleration *of that instant* (the smoother over B's encoder-measured position), estimates
the local contact stiffness by regressing the measured force on B's measured position of
the same instants over the last ``N`` samples, and moves the force from where B was then to
where the virtual body will be in the middle of this cycle:

.. math::  F_c(t_p) = F_m(t_p) + m_p\,\hat a_B(t_p), \qquad
           \hat k = -\frac{M}{M - m_p}\,\frac{\mathrm{cov}(F_m, x_m)}{\mathrm{var}(x_m)} \ge 0,

.. math::  \hat F_c = F_c(t_p) - \hat k\,\big(x_v(t) + t_a v_v(t) - x_m(t_p)\big),
           \qquad t_a = \Delta t/2 + 1/(2 f_s)

(:func:`predictor_lead_s`: eq. (1) holds its input over the cycle, and the sample is its
period's mean, half a sensor period older than its time stamp). The payload's inertia is not
put back from a measurement: eq. (1) supplies it itself, implicitly in the step
(:meth:`~app.control.admittance.AdmittanceController.with_own_inertia`), so the virtual body
moves as the emulated body of mass :math:`m + m_p` with no lag on that inertia; with
``compensation.inertial`` (mass m) nothing is put back. The arm is led over its own
command-path lag (:func:`app.control.tracking.command_path_lag_s`, latency plus drive lag:
the predictor covers the sensor, the lead the arm). Every parameter is the loop model's
(sensor delay and rate, cycle, command latency, drive lag), none fitted to a preset.

Why each piece (measured on the short runs of astro_landing and velocity_profile, realistic
arm, 0 and 10 ms): without the lead ahead :math:`t_a`, the ideal arm (exact encoders, no
latency or drive lag) gains +2.5 / +3.5 % restitution at 0 ms on both (the 1.25 ms of hold
and sensor mean acting as a delay, 2.5 %/ms and 3.5 %/ms); the former pairing (the
smoother's acceleration of ``h + D`` ago with the sample of ``D``, the inertial force put back
from the extrapolated measured acceleration) left the two presets at +3.6 % and -0.5 %
because the residual inertial force and the arm's lag mattered with opposite signs for a
stiff spring and a damped mat; with the exact pairing and the implicit inertia the ideal arm
is within 1 % on both at 0 and 10 ms, and the realistic arm's remaining error (vp +2.8 %,
astro -4.9 % at 10 ms) was the arm's 4 ms command-path lag: the physical body overshoots the
virtual one when contact ends (velocity_profile: virtual rebound 0.0843 m/s, the body's
0.0879 m/s at contact end). With the lead: within 1 % on both. The smoother runs over B's
position, not over the joint angles: :math:`J\ddot q` misses :math:`\dot J\dot q`
(~0.03 m/s^2 at 0.13 m/s), a steady false force that tipped ASTRO over 3 s of flight.

The stiffness comes from the measured force, not from :math:`F_c`: eq. (1) accelerates B by
the contact force over the mass it moves, :math:`M` (:math:`\ddot x_B = F_c/M` along the
contact, the arm tracking it), so the payload's inertial force takes :math:`m_p/M` of every
change of :math:`F_c` and the measured force's stiffness is :math:`k\,(M - m_p)/M`. The
smoother's acceleration carries the encoders' quantization (:math:`m_p \hat a_B` about
0.5 N rms at h = 5, against the sensor's 0.0125 N): regressed, it reads a stiffness of
about :math:`5000` N/m at 0.03 m/s whatever the contact, which the clip at 0 rectifies into
a push against the motion, and the h + t_a of travel multiplies it. Measured on the
``soft_landing`` plan (limbs crouching in free flight, their reaction on the sensor
0.5-1 N, above the contact threshold): that regression pushed 47 mN s against the fall over
the 0.4 s crouch (3.2 mm/s on the 14.6 kg body; touchdown +99 ms late against the
free-floating reference), the measured force's 7.0 mN s (+6 ms, with the noise floor
below). (With ``M < 2 m_p``, a
light virtual mass with inertial compensation, the gain would amplify the sensor's noise:
:math:`F_c` is regressed there.)

An axis counts as in contact only while the measured force exceeds the threshold too, so an
acceleration estimate's noise never turns into a (clipped, hence braking) stiffness. The
inertial force is removed only on an axis where the sensor senses a force
(:meth:`ForcePredictor.sensed`): the sample exceeds the sensor's noise floor
(:func:`predictor_noise_floor_N`, 6 sigma), or the mean of the samples over the last
:data:`NOISE_WINDOW_S` exceeds that mean's own noise floor (6 sigma / sqrt(n)). A sensor
that senses nothing holds no inertial force worth removing: :math:`m_p \hat a_B` there is
only the estimate's error, or, where the sensor does not see the arm's accelerations (the
fake Net F/T reports the payload's weight alone), a push with the arm (measured on the fake
rig: the arm jerking 0.6 m/s^2 rms as the engine ran behind real time in bursts changed the
free-flying body's 0.13 m/s by up to 0.011 m/s in 0.25 s; at 2.4 m/s^2 rms, while the
smoother timed B's positions by their receive time instead of the arm's clock,
``ArmState.t_sample_s``, it slowed it by 0.02 to 0.19 m/s, reversing it once). The decision
must not rest on the sample alone: a real sample holds the very inertial force
:math:`-m_p a_B` being removed, so a per-sample gate on a weak force selects the samples by
the arm's acceleration of the instant and rectifies it into a steady push. Measured on the
``soft_landing`` plan (after the crouch the limbs' reaction 0.04 N, below the 0.075 N floor,
the arm's jitter :math:`m_p \hat a_B` 0.4 N rms): the per-sample gate was open 13 % of the
time and added -11 mN s before touchdown, and the touchdown moved by -13 .. +37 ms as the
crouch's start moved by -13 .. +30 ms (the link's jitter; the free-floating reference: 0 ms).
The 0.1 s mean (long against the arm's 25 Hz servo, so whether an axis senses does not
depend on one instant's acceleration) senses that steady 0.04 N (its floor 7.5 mN) and
never the fake sensor's noise: the touchdown moves 0 .. +11 ms for the crouch's start
moved by 13 ms either way (+4 ms on the asteroid link's -13 ms), what is left being the
stiffness's clip at 0 through the crouch (above). This is
force prediction from an estimated contact stiffness as in HIL contact simulators
(K. Osaki, A. Konno, M. Uchiyama, "Delay time compensation for a hybrid simulator", Advanced
Robotics 24(8-9), 2010; DLR EPOS contact dynamics, T. Boge et al.). Splitting off the payload
inertia matters: a prediction that also extrapolates ``-m_p a`` puts a lead on the inertial
feedback loop, unstable once :math:`(m_p/m)\sqrt{1+\omega^2 D^2} > 1` below the servo
bandwidth (measured: a linear extrapolation of the raw wrench over 22 ms diverged in free
flight). Rotational axes pass through unchanged.

**Passivity controller** (:class:`PassivityController`, ``mode: passivity``): the observer /
controller (PO/PC) of

    J.-H. Ryu, D.-S. Kwon, B. Hannaford, "Stable Teleoperation With Time-Domain Passivity
    Control", IEEE T-RA 20(2), 2004; B. Hannaford, J.-H. Ryu, "Time-Domain Passivity Control
    of Haptic Interfaces", IEEE T-RA 18(1), 2002; applied to HIL contact emulation as in
    C. Preusche, G. Hirzinger et al. (DLR OOS-SIM/EPOS).

Each cycle the observer (:class:`app.control.passivity.PassivityObserver`) compares the
energy the model stores with the energy that entered through the port; when the model holds
more than it was given (``E_net > threshold``) a mass-proportional variable damper

.. math::  w_{out} = w_{in} - \beta\, m \circ v,\qquad
           \beta = \min\!\left(\frac{E_{net} - E_{th}}{2 E_{kin}\,\Delta t},
                                \frac{\beta_{max}\Delta t}{\Delta t}\right)

removes the surplus within one cycle (``E_kin = 1/2 sum m v^2``); ``beta dt`` is capped so
the damper never reverses the velocity. With no surplus ``w_out = w_in`` exactly. It makes
the port passive and is exact on a rigid wall (:mod:`app.analysis.virtual_bounce`), but on
the compliant-limbed robot it over-compensates: the surplus it sees (measured 0.064 J at
10 ms, the simulator's true port surplus 0.058 J) exceeds the rebound's excess kinetic
energy (0.040 J) because the delayed trajectory also changes what the limbs dissipate, and
55 % of it builds up during compression, where the damper stretches the contact.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from app.config import Config
from app.control import kernels
from app.control.passivity import PassivityObserver, TwistDelayLine
from app.model.pa10 import ArmFrames, PA10Kinematics


class PassivityController:
    """Observer + variable damper that dissipates the energy the loop delay creates."""

    def __init__(
        self,
        dt: float,
        m: np.ndarray | list[float],
        delay_steps: int = 0,
        threshold_J: float = 0.0,
        max_beta_dt: float = 0.5,
        compiled: bool = False,
    ) -> None:
        """dt: control period [s]. m: (6,) virtual mass/inertia of eq. (1).
        delay_steps: sensor delay in cycles; the wrench is paired with the twist that old.
        threshold_J: energy surplus tolerated before damping (noise deadband) [J].
        max_beta_dt: cap of beta * dt per cycle (0 < cap <= 1) [-]. compiled: step with
        :func:`app.control.kernels.passivity_step` (the same maths, compiled; the
        observer's figures are copied back every step) instead of the reference below."""
        if not 0.0 < max_beta_dt <= 1.0:
            raise ValueError(f"max_beta_dt must be in (0, 1], got {max_beta_dt}")
        self.dt = float(dt)
        self.m = m
        self.threshold_J = float(threshold_J)
        self.max_beta_dt = float(max_beta_dt)
        self.observer = PassivityObserver(dt)
        self._compiled = bool(compiled)
        if self._compiled:
            kernels.load()
        self._state = np.zeros(kernels.PC_STATE)
        self.reset(0.0, delay_steps)

    @property
    def m(self) -> list[float]:
        """(6,) virtual mass/inertia of the damper's energy [kg, kg m^2] (live-settable)."""
        return self._m

    @m.setter
    def m(self, m: np.ndarray | list[float]) -> None:
        self._m = [float(x) for x in m]
        self._m_array = np.array(self._m)

    @property
    def dissipated_J(self) -> float:
        """Energy the damper has removed so far (estimate: beta sum m v^2 dt) [J]."""
        return float(self._state[kernels.PC_DISSIPATED])

    @property
    def beta_1_s(self) -> float:
        """Damper rate of the last step [1/s]."""
        return float(self._state[kernels.PC_BETA])

    def reset(self, model_energy_J: float, delay_steps: int | None = None) -> None:
        """Start afresh (e.g. when emulation starts) from the model's stored energy [J]."""
        self.observer.reset(model_energy_J)
        if delay_steps is not None:
            self._delay = TwistDelayLine(delay_steps)
            self._ring = np.zeros((delay_steps + 1, 6))
        self._state[:] = 0.0
        self._state[kernels.PC_E_MODEL0] = self.observer.e_model0_J

    def step(self, wrench_W: np.ndarray, twist_W: np.ndarray, model_energy_J: float) -> np.ndarray:
        """The wrench to feed eq. (1) this cycle [N, N m].

        wrench_W: (6,) compensated measured wrench. twist_W: (6,) body twist now (the
        virtual twist, or better the arm's measured tip twist). model_energy_J: energy
        stored in the virtual model now, before this cycle's update [J].
        """
        st = self._state
        if self._compiled:
            out = np.empty(6)
            damped = kernels.passivity_step(
                wrench_W, twist_W, self._ring, st, self._m_array, self.dt, self.threshold_J,
                self.max_beta_dt, model_energy_J, out,
            )  # fmt: skip
            self.observer.restore(float(st[kernels.PC_E_PORT]), float(st[kernels.PC_POWER]))
            return out if damped else wrench_W
        self.observer.update(wrench_W, self._delay.push(twist_W))
        surplus = self.observer.net(model_energy_J) - self.threshold_J
        st[kernels.PC_BETA] = 0.0
        if surplus <= 0.0:
            return wrench_W
        v = twist_W.tolist() if isinstance(twist_W, np.ndarray) else list(twist_W)
        two_ke = sum(mi * vi * vi for mi, vi in zip(self.m, v, strict=True))
        if two_ke <= 0.0 or not math.isfinite(two_ke):
            return wrench_W
        beta = min(surplus / (two_ke * self.dt), self.max_beta_dt / self.dt)
        st[kernels.PC_BETA] = beta
        st[kernels.PC_DISSIPATED] += beta * two_ke * self.dt
        return np.asarray(wrench_W, dtype=float) - beta * np.asarray(self.m) * np.asarray(v)


def tip_velocity_W(frames: ArmFrames, p_tip_W: np.ndarray, qd: np.ndarray) -> np.ndarray:
    r"""(3,) linear velocity of a point on the flange from measured joint rates [m/s].

    frames: the arm's FK pass (``PA10Kinematics.chain(q)``). p_tip_W: (3,) the point in W
    [m]. qd: (7,) joint velocities [rad/s]. :math:`v = J_{lin}(q)\,\dot q` with the
    geometric Jacobian's linear rows.
    """
    return PA10Kinematics.jacobian_from_chain(frames, p_tip_W)[:3] @ np.asarray(qd, dtype=float)


def predictor_lead_s(cfg: Config) -> float:
    r"""How far ahead of the virtual body's pose the predictor puts the contact force [s]:
    the zero-order hold (eq. 1 holds q over the cycle, so the force wanted is the one at
    mid-cycle, :math:`\Delta t/2`) plus the sensor's averaging (a sample is the mean over
    its period, centred half a sensor period, :math:`1/(2 f_s)`, before its time stamp)."""
    return 0.5 * cfg.loop.dt + 0.5 / cfg.sensor.rate_hz


V_FLOOR_M_S = 0.003
"""Velocity below which the stiffness regression is damped out [m/s]: its denominator gets
the spread of ``window`` samples moving at this speed, so a body at rest reads k = 0."""


FORCE_GAIN_MIN_MASS_RATIO = 2.0
"""Least emulated mass, in payload masses, whose contact stiffness the predictor regresses
on the measured force (gain M / (M - m_p) <= 2); lighter, on the contact-force estimate
(:attr:`ForcePredictor.force_gain`; the contact bound of :mod:`app.control.mass_stability`)."""


NOISE_FLOOR_SIGMAS = 6.0
"""A measured force within this many of the sensor's noise sigmas counts as no force [-]."""


NOISE_WINDOW_S = 0.1
"""Span of the samples whose mean decides whether the sensor senses a weak force [s]
(:meth:`ForcePredictor.sensed`): long against the arm's servo period (25 Hz), so the
decision does not follow the inertial force of one instant."""


def predictor_noise_floor_N(cfg: Config) -> float:
    """The force predictor's noise floor [N]: :data:`NOISE_FLOOR_SIGMAS` times the sensor's
    largest force noise sigma (``sensor.noise_std``; 6 sigma: about 2e-9 of the samples
    of noise alone exceed it)."""
    return NOISE_FLOOR_SIGMAS * max(float(x) for x in cfg.sensor.noise_std[:3])


class ForcePredictor:
    """Contact-force prediction over the loop delay by a contact-stiffness estimate
    (module docstring); translational axes, rotational ones pass through."""

    def __init__(
        self,
        dt: float,
        payload_mass_kg: float,
        sensor_delay_steps: int,
        window: int = 5,
        contact_threshold_N: float = 0.5,
        accel_age_steps: int | None = None,
        body_mass_kg: float | None = None,
        noise_floor_N: float = 0.0,
        noise_window_s: float = NOISE_WINDOW_S,
        compiled: bool = False,
        no_pull: bool = False,
    ) -> None:
        """dt: control period [s]. payload_mass_kg: real mass below the sensor [kg].
        sensor_delay_steps: age of a wrench sample when it arrives [cycles] (>= 0).
        window: samples in the stiffness regression (>= 2) [cycles].
        contact_threshold_N: an axis is in contact (k estimated) while the contact force
        along it exceeds this [N]; below it k = 0, so sensor noise in free flight never
        turns into a stiffness that the predictor would multiply by the delay's travel.
        accel_age_steps: age of the acceleration signal given to :meth:`step` [cycles]
        (the encoder smoother's half-width); None: no signal, the difference of the
        measured tip velocity (half a cycle old) is used. Wrench, acceleration and tip
        position are paired at the older of the two ages (:attr:`pairing_steps`).
        body_mass_kg: mass eq. (1) moves B with, M [kg] (the emulated body's: m + m_p
        when eq. (1) supplies the payload's inertia, m with inertial compensation); with
        M >= 2 m_p the stiffness is regressed on the measured force (:attr:`force_gain`);
        None or lighter: on the contact-force estimate itself.
        noise_floor_N: the payload's inertial force is removed on an axis only while the
        measured force, or its mean over ``noise_window_s``, exceeds this [N] (the mean's
        floor this over sqrt(n): :meth:`sensed`; :func:`predictor_noise_floor_N`): a force
        the sensor cannot tell from its noise holds no inertial force worth removing, and
        removing :math:`m_p \\hat a` there adds only the acceleration estimate's error (an
        arm whose accelerations the sensor does not see, e.g. the fake rig's, would push
        the virtual body with it). noise_window_s: span of that mean [s] (>= dt; one
        sample: the gate of the sample alone). compiled: step with
        :func:`app.control.kernels.force_predictor_step` (the same maths on ring buffers,
        compiled) instead of the reference below (:meth:`sensed` then stays the
        reference's, unused by the step). no_pull: a predicted force of the opposite sign
        to the contact force it was predicted from is 0 (the extrapolation past lift-off
        of a body lighter than the payload, :class:`~app.control.virtual_body.AdmittanceInput`)."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (noise_window_s >= dt and math.isfinite(noise_window_s)):
            raise ValueError(f"noise_window_s must be >= dt = {dt} s, got {noise_window_s!r}")
        if sensor_delay_steps < 0 or window < 2 or (accel_age_steps or 0) < 0:
            raise ValueError(
                "sensor_delay_steps >= 0, window >= 2 and accel_age_steps >= 0 needed, "
                f"got {sensor_delay_steps}, {window}, {accel_age_steps}"
            )
        self.dt = float(dt)
        self.m_p = float(payload_mass_kg)
        self.delay_steps = int(sensor_delay_steps)
        self.window = int(window)
        self.contact_threshold_N = float(contact_threshold_N)
        self.noise_floor_N = float(noise_floor_N)
        self.no_pull = bool(no_pull)
        self.accel_age_steps = accel_age_steps
        age = 0 if accel_age_steps is None else int(accel_age_steps)
        self.pairing_steps = max(self.delay_steps, age)
        """Age of the instant the force, acceleration and tip position are paired at
        [cycles]."""
        M = body_mass_kg
        self.force_gain = (
            M / (M - self.m_p)
            if M is not None and M >= FORCE_GAIN_MIN_MASS_RATIO * self.m_p
            else None
        )
        r"""Contact stiffness per unit stiffness of the measured force, :math:`M/(M - m_p)`
        (module docstring); None: the contact-force estimate is regressed."""
        self.eps_m2 = window * (window * window - 1) / 12.0 * (V_FLOOR_M_S * dt) ** 2
        self._k: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._f: deque[tuple[float, float, float]] = deque(
            maxlen=self.pairing_steps - self.delay_steps + 1
        )
        self._a: deque[tuple[float, float, float]] = deque(maxlen=self.pairing_steps - age + 1)
        self._p: deque[tuple[float, float, float]] = deque(maxlen=self.pairing_steps + 1)
        self._fc: deque[tuple[float, float, float]] = deque(maxlen=window)
        self._fm: deque[tuple[float, float, float]] = deque(maxlen=window)
        self._x: deque[tuple[float, float, float]] = deque(maxlen=window)
        self._v_prev: tuple[float, float, float] | None = None
        self._noise: deque[tuple[float, float, float]] = deque(
            maxlen=max(1, round(noise_window_s / dt))
        )
        self._noise_sum = [0.0, 0.0, 0.0]
        """Sum of the measured forces in ``_noise`` per axis [N]."""
        self._compiled = bool(compiled)
        if self._compiled:
            kernels.load()
            self._hist = np.zeros((self.pairing_steps + 1, 9))
            self._win = np.zeros((window, 9))
            self._noise_ring = np.zeros((self._noise.maxlen or 1, 3))
            self._state = np.zeros(kernels.FP_STATE)
            self._params = np.zeros(kernels.FP_PARAMS)
            par = self._params
            par[kernels.FP_MASS] = self.m_p
            par[kernels.FP_THRESHOLD] = self.contact_threshold_N
            par[kernels.FP_FLOOR] = self.noise_floor_N
            par[kernels.FP_GAIN] = 0.0 if self.force_gain is None else self.force_gain
            par[kernels.FP_EPS] = self.eps_m2
            par[kernels.FP_INV_DT] = 1.0 / self.dt
            par[kernels.FP_DELAY] = self.delay_steps
            par[kernels.FP_AGE] = age
            par[kernels.FP_NO_PULL] = float(self.no_pull)
            self._no_accel = np.zeros(3)

    @property
    def k_N_m(self) -> tuple[float, ...]:
        """Contact stiffness estimate of the last full window, per translational axis
        [N/m]."""
        if self._compiled:
            k = self._state[kernels.FP_K : kernels.FP_K + 3]
            return (float(k[0]), float(k[1]), float(k[2]))
        return self._k

    def reset(self) -> None:
        """Forget the history (emulation starts; the first cycles pass the wrench through)."""
        for d in (self._f, self._a, self._p, self._fc, self._fm, self._x, self._noise):
            d.clear()
        self._noise_sum = [0.0, 0.0, 0.0]
        self._v_prev = None
        self._k = (0.0, 0.0, 0.0)
        if self._compiled:
            self._state[:] = 0.0

    def sensed(self, f: Sequence[float]) -> tuple[bool, bool, bool]:
        r"""Whether the sensor senses a force on each translational axis at the measured
        force f [N], the newest sample of the noise window (added here, once per sample):
        :math:`|f| > F_{floor}` or :math:`|\bar f| > F_{floor}/\sqrt{n}` over the window's
        n samples (the same 6 sigma for the mean of n independent samples)."""
        w, total = self._noise, self._noise_sum
        if len(w) == w.maxlen:
            old = w[0]
            for i in range(3):
                total[i] -= old[i]
        w.append((f[0], f[1], f[2]))
        for i in range(3):
            total[i] += f[i]
        floor = self.noise_floor_N
        floor_sum = floor * math.sqrt(len(w))  # |sum| > n floor / sqrt(n)
        return (
            abs(f[0]) > floor or abs(total[0]) > floor_sum,
            abs(f[1]) > floor or abs(total[1]) > floor_sum,
            abs(f[2]) > floor or abs(total[2]) > floor_sum,
        )

    def _stiffness(self, axis: int) -> float:
        """k = -g cov(F_m, x) / var(x) over the window (g = :attr:`force_gain`; without it
        F_c for g F_m), >= 0 (a contact never pulls) [N/m]."""
        gain = self.force_gain
        series = self._fc if gain is None else self._fm
        n = len(series)
        fm = sum(f[axis] for f in series) / n
        xm = sum(x[axis] for x in self._x) / n
        sxx = sxf = 0.0
        for f, x in zip(series, self._x, strict=True):
            d = x[axis] - xm
            sxx += d * d
            sxf += d * (f[axis] - fm)
        return max(-sxf / (sxx + self.eps_m2), 0.0) * (1.0 if gain is None else gain)

    def _acceleration(
        self, v_tip_W: Sequence[float] | np.ndarray, a_tip_W: Sequence[float] | np.ndarray | None
    ) -> tuple[float, float, float]:
        if a_tip_W is not None:
            return (float(a_tip_W[0]), float(a_tip_W[1]), float(a_tip_W[2]))
        v = (float(v_tip_W[0]), float(v_tip_W[1]), float(v_tip_W[2]))
        pv = self._v_prev if self._v_prev is not None else v
        self._v_prev = v
        inv = 1.0 / self.dt
        return ((v[0] - pv[0]) * inv, (v[1] - pv[1]) * inv, (v[2] - pv[2]) * inv)

    def _contact_force(
        self, f: Sequence[float], a: Sequence[float], sensed: Sequence[bool]
    ) -> tuple[float, float, float]:
        """F_c = F_m + m_p a on the axes where the sensor senses a force (:meth:`sensed`);
        F_m itself elsewhere (no force sensed: no inertial force to remove)."""
        mp = self.m_p
        return tuple(  # type: ignore[return-value]
            f[i] + mp * a[i] if sensed[i] else f[i] for i in range(3)
        )

    def step(
        self,
        wrench_W: np.ndarray,
        v_tip_W: Sequence[float] | np.ndarray,
        p_tip_W: Sequence[float] | np.ndarray,
        p_target_W: Sequence[float] | np.ndarray,
        a_tip_W: Sequence[float] | np.ndarray | None = None,
    ) -> np.ndarray:
        """The contact wrench predicted at p_target_W [N, N m], (6,) in W: the payload's
        inertial force removed (the caller supplies the emulated body's own).

        wrench_W: (6,) compensated measured wrench at B (``sensor_delay_steps`` old).
        v_tip_W, p_tip_W: measured velocity [m/s] and position [m] of B now (joints).
        p_target_W: where the contact force is wanted [m] (the virtual body, ahead by the
        hold and the sensor's averaging, :class:`~app.control.virtual_body.AdmittanceInput`).
        a_tip_W: B's acceleration ``accel_age_steps`` old [m/s^2] (the encoder smoother's);
        None: the difference of v_tip_W over the cycle.
        """
        if self._compiled:
            w_out = np.empty(6)
            kernels.force_predictor_step(
                np.ascontiguousarray(wrench_W, dtype=float),
                np.ascontiguousarray(v_tip_W, dtype=float),
                np.ascontiguousarray(p_tip_W, dtype=float),
                np.ascontiguousarray(p_target_W, dtype=float),
                self._no_accel if a_tip_W is None else np.ascontiguousarray(a_tip_W, dtype=float),
                a_tip_W is not None, self._hist, self._win, self._noise_ring, self._state,
                self._params, w_out,
            )  # fmt: skip
            return w_out
        a = self._acceleration(v_tip_W, a_tip_W)
        f = wrench_W.tolist() if isinstance(wrench_W, np.ndarray) else list(wrench_W)
        self._f.append((f[0], f[1], f[2]))
        self._a.append(a)
        self._p.append((float(p_tip_W[0]), float(p_tip_W[1]), float(p_tip_W[2])))
        if len(self._p) <= self.pairing_steps:  # not yet a paired instant: pass through
            floor = self.noise_floor_N  # (the window starts with the first paired sample)
            alone = (abs(f[0]) > floor, abs(f[1]) > floor, abs(f[2]) > floor)
            return np.array((*self._contact_force(f, a, alone), *f[3:6]))
        fo, ao, xo = self._f[0], self._a[0], self._p[0]  # all of the pairing instant
        fc = self._contact_force(fo, ao, self.sensed(fo))
        self._fc.append(fc)
        self._fm.append(fo)
        self._x.append(xo)
        if len(self._fc) < self.window:
            return np.array((*fc, *f[3:6]))
        th = self.contact_threshold_N
        k = tuple(  # in contact: the measured force too (acceleration noise is not contact)
            self._stiffness(i) if abs(fc[i]) > th and abs(fo[i]) > th else 0.0 for i in range(3)
        )
        self._k = k
        out = [fc[i] - k[i] * (float(p_target_W[i]) - xo[i]) for i in range(3)]
        if self.no_pull:  # a contact never pulls
            out = [0.0 if out[i] * fc[i] < 0.0 else out[i] for i in range(3)]
        return np.array((out[0], out[1], out[2], f[3], f[4], f[5]))
