r"""Inertial compensation from the arm's measured motion, aligned with the wrench sample.

The F/T sensor reads the contact wrench minus the payload's own inertial force. A sample
that arrives now is ``D = sensor.delay_s`` old:

.. math:: w_S(t) = w_c(t - D) - m_p\, a_c(t - D)

(``a_c`` the payload CoM's acceleration). To emulate a body of mass m (in particular
m < m_p, the robot's own mass) the controller adds the inertial wrench back, so eq. (1)
sees the contact wrench alone and supplies the mass m itself.

**Which acceleration.** :class:`InertialCompensation` takes it from the arm's *measured*
joint motion (the servo interface's joint velocities through the Jacobian,
:math:`\nu_B = J(q)\dot q`, differenced over one cycle), paired with the wrench sample of
the *same instant* (the history is kept ``D`` cycles):

.. math:: q = w_S(t) + m_p\, \hat a_c(t - D).

Why this one and not the others:

- the virtual body's own (commanded) acceleration, the former scheme, is not the
  acceleration the sensor saw: the arm follows it through the command latency and the servo
  lag, and the sample is ``D`` older still. The mismatch :math:`m_p(a_v(t-1) -
  a_{arm}(t-D))` is fed back into eq. (1) with gain :math:`m_p/m`, which diverges below a
  mass of the order of ``m_p`` (:mod:`app.control.mass_stability`: 4.7 kg on astro_landing;
  the old runs diverged at 4 kg and held at 6 kg);
- the delayed wrench itself (extrapolating ``-m_p a`` from it) puts a lead on the same loop
  (:mod:`app.control.delay_compensation`);
- a model of the servo driven by the commands is noise-free but misses what the model
  does not know (the arm yielding to the contact force, payload-dependent servo gains);
  the encoders see it.

With the measured acceleration at the sample's instant the inertial force cancels to within
the measurement: what stays in the loop is the estimate's error, not the servo lag or the
loop delay, and the bound on m drops far below the robot's mass
(:func:`app.control.mass_stability.mass_bound`; ``arm.servo`` and the encoders' latency
enter there; with ``arm.ik.servo_feedforward`` the arm passes high frequencies
unattenuated, and a velocity estimate 1 ms late already raises the bound to 3.3 kg). Its
price is noise: differencing the measured joint velocities amplifies their noise by
``sqrt(2)/dt``; ``window_cycles`` differences over several cycles (the estimate is then
centred ``(w-1)/2`` cycles earlier and the pairing moves by as much, so the alignment holds
while ``w <= 2 D + 1``).

Simplifications (as :func:`~app.control.wrench.inertial_wrench_W`): the payload is a rigid
point mass at its CoM; the limbs' own motion relative to the base is physical (it is part
of the robot in both worlds) and is not compensated.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from app.control.wrench import inertial_wrench_W


class InertialCompensation:
    """The payload's inertial wrench at the instant of the wrench sample (module docstring)."""

    def __init__(
        self, dt: float, payload_mass_kg: float, align_steps: int, window_cycles: int = 1
    ) -> None:
        """dt: control period [s]. payload_mass_kg: real mass below the sensor [kg].
        align_steps: age of the wrench the compensation is added to [cycles] (the sensor
        delay; 0 when that wrench is already of now). window_cycles: the acceleration is
        the velocity difference over this many cycles (>= 1)."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if align_steps < 0 or window_cycles < 1:
            raise ValueError(
                f"align_steps >= 0 and window_cycles >= 1 needed, got {align_steps}, "
                f"{window_cycles}"
            )
        self.dt = float(dt)
        self.mass_kg = float(payload_mass_kg)
        self.window = int(window_cycles)
        self.lag_steps = max(int(align_steps) - (self.window - 1) // 2, 0)
        """How many cycles back the estimate is taken (the window's centre then sits on the
        sample's instant)."""
        self._twist: deque[np.ndarray] = deque(maxlen=self.window + 1)
        self._past: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=self.lag_steps + 1)

    def reset(self) -> None:
        """Forget the history (emulation starts: the first cycles add nothing)."""
        self._twist.clear()
        self._past.clear()

    def step(
        self,
        J_B_W: np.ndarray,
        qd_rad_s: np.ndarray,
        com_W_rel_B: np.ndarray,
        accel_W: np.ndarray | None = None,
    ) -> np.ndarray:
        """(6,) wrench to add to the sensor's wrench at B, in W [N, N m].

        J_B_W: (6, 7) geometric Jacobian of B in W this cycle; qd_rad_s (7,):
        measured joint velocities [rad/s]; com_W_rel_B (3,): payload CoM relative to B, in W
        [m]. accel_W (6,): B's measured acceleration from elsewhere [m/s^2, rad/s^2] (the
        encoder smoother the force predictor uses, so its put-back inertial force cancels
        exactly); None: the difference of J qd. Zero until a full window (and the alignment
        line) has been seen.
        """
        if accel_W is None:
            self._twist.append(J_B_W @ np.asarray(qd_rad_s, float))
            if len(self._twist) <= self.window:
                return np.zeros(6)
            accel = (self._twist[-1] - self._twist[0]) / (self.window * self.dt)
        else:
            accel = np.asarray(accel_W, dtype=float)
        self._past.append((accel, np.asarray(com_W_rel_B, dtype=float).copy()))
        if len(self._past) <= self.lag_steps:
            return np.zeros(6)
        a, r = self._past[0]
        return inertial_wrench_W(self.mass_kg, r, a[:3], a[3:])
