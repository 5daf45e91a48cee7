r"""Joint accelerations from encoder angles, estimated at the age of the F/T sample.

The force predictor (:mod:`app.control.delay_compensation`) removes the payload's inertial
force from a wrench sample that is ``D = sensor.delay_s`` old, so it needs the arm's
acceleration *at t - D*, not now. What the servo interface gives is poor for
differentiating: angles quantized to ``arm.encoders.resolution_rad``, a velocity that is the
filtered difference of those angles plus noise; a difference of a difference turns one
encoder count into metres per second squared. (A Kalman filter with the servo model as
process model was tried first: the servo's compliance under the impact is a disturbance the
model cannot predict, so a smooth filter missed the first 10 ms of the impact by 0.6 m/s^2
at the tip and a fast one was as noisy as differencing; measured on astro_landing.)

Because the sample is old, the encoder angles on *both* sides of its instant are already
known: the acceleration there is the second derivative of a least-squares quadratic over a
window centred on it (a Savitzky-Golay smoother; zero lag, exact for any quadratic motion),

.. math:: \hat a(t - h) = \sum_{j=-h}^{h} w_j\, q(t - h + j\Delta t), \qquad
          w_j = \frac{2\,(j^2 - \overline{j^2})}{\Delta t^2 \sum_i (i^2 - \overline{j^2})^2},

with :math:`h = \max(D/\Delta t, h_{min})` cycles, :math:`\overline{j^2}` the mean of
:math:`j^2` over the window. With white angle noise :math:`\sigma` its standard deviation is
:math:`\sigma \sqrt{\sum w_j^2}` (0.023 rad/s^2 for h = 10, one count of 6e-6 rad). The angles
are the measurement; the reported velocity is not used (it is a function of the same angle
samples: no information they lack, only its filter's lag and noise).

How the predictor uses it (:mod:`app.control.delay_compensation`): over B's measured
position (``size=3``), so the estimate is B's acceleration with the :math:`\dot J \dot q`
term that :math:`J\ddot q` misses; the predictor holds the wrench sample until it is as old
(h cycles) and removes the payload's inertial force with the acceleration of that instant.
The joint-angle smoother serves the angular part of the inertial compensation with the
predictor. (The former pairing, the acceleration of h + D ago with the sample of D and a
put-back extrapolated from it, left velocity_profile +3.6 % and astro_landing -0.5 % apart at
10 ms; :mod:`app.control.delay_compensation` says what the two presets disagreed about.)
"""

from __future__ import annotations

import numpy as np

from app.control import kernels

N_JOINTS = 7
MIN_HALF_WIDTH = 5
"""Smallest half-width h of the window [cycles]: below it quantization noise dominates."""


def smoother_half_width(sensor_delay_cycles: int) -> int:
    """Half-width h [cycles] of the smoother for a wrench sample this many cycles old:
    max(D, MIN_HALF_WIDTH) (the estimate is then h old; the one place that picks it, for
    the controller and for the mass bound of :mod:`app.control.mass_stability`)."""
    return max(int(sensor_delay_cycles), MIN_HALF_WIDTH)


def quadratic_acceleration_weights(half_width: int, dt: float) -> np.ndarray:
    """(2h+1,) weights w_j, oldest first, giving the second derivative of the least-squares
    quadratic through 2h+1 equally spaced samples at the window's centre [1/s^2]."""
    if half_width < 1 or not dt > 0.0:
        raise ValueError(f"half_width >= 1 and dt > 0 needed, got {half_width}, {dt}")
    j = np.arange(-half_width, half_width + 1, dtype=float)
    c = j * j - np.mean(j * j)
    return 2.0 * c / (dt * dt * np.sum(c * c))


class JointAccelerationSmoother:
    """Joint accelerations about ``half_width`` cycles ago from the encoder angles of the
    last ``2 half_width dt`` seconds.

    Each new arm sample (a new time stamp; a driver that repeats its latest state between
    the arm's own cycles, e.g. the PA10's 2 ms, adds nothing) enters a ring; the fit is the
    least-squares quadratic in time over the samples inside the window, so unequal or
    missing samples are weighted as they come. With one sample per cycle the weights are
    :func:`quadratic_acceleration_weights`.
    """

    def __init__(
        self, dt: float, half_width: int, size: int = N_JOINTS, compiled: bool = False
    ) -> None:
        """dt: control period [s]. half_width: h [cycles] (>= 1); the estimate is h old.
        size: length of a sample (7 joint angles; 3 for B's position in W, whose second
        derivative is then the tip acceleration with the J' qd term J qdd leaves out).
        compiled: update with :func:`app.control.kernels.smoother_update` (the same maths,
        compiled) instead of the numpy reference below."""
        self.half_width = int(half_width)
        self.weights = quadratic_acceleration_weights(self.half_width, dt)
        n = len(self.weights)
        self.span_s = (n - 1) * dt
        """Time the window covers [s]."""
        self._tol_s = 0.25 * dt
        self._compiled = bool(compiled)
        if self._compiled:
            kernels.load()
        self._q = np.zeros((n, int(size)))
        self._t = np.zeros(n)
        self._w = np.zeros(n)
        self._x = np.zeros(n)
        self._state = np.zeros(kernels.SMOOTH_STATE)
        """The ring's next slot, its sample count, the first sample's time [s]."""
        self.qdd_rad_s2 = np.zeros(int(size))
        """(size,) joint accelerations at the window's mean time, about h cycles ago
        [rad/s^2] (0 until the window is covered)."""

    def reset(self) -> None:
        """Forget the window (it reads 0 until it is covered again)."""
        self._state[:] = 0.0
        self.qdd_rad_s2[:] = 0.0

    def update(self, q_rad: np.ndarray, t_s: float) -> np.ndarray:
        """Add the arm's sample of angles [rad] (size,) taken at t_s [s] (a repeated time
        stamp is ignored); the accelerations about h cycles ago (the same array, updated
        in place)."""
        if self._compiled:
            kernels.smoother_update(
                self._q, self._t, self._state, q_rad, t_s, self.span_s, self._tol_s,
                self.qdd_rad_s2,
            )  # fmt: skip
            return self.qdd_rad_s2
        n, state = len(self._t), self._state
        head, count = int(state[kernels.SMOOTH_HEAD]), int(state[kernels.SMOOTH_COUNT])
        if count:
            if abs(t_s - self._t[(head - 1) % n]) < self._tol_s:
                return self.qdd_rad_s2
        else:
            state[kernels.SMOOTH_T_FIRST] = t_s
        self._q[head] = q_rad
        self._t[head] = t_s
        count = min(count + 1, n)
        state[kernels.SMOOTH_HEAD] = (head + 1) % n
        state[kernels.SMOOTH_COUNT] = count
        if t_s - state[kernels.SMOOTH_T_FIRST] < self.span_s - self._tol_s:
            return self.qdd_rad_s2
        w, x = self._w, self._x
        np.greater_equal(self._t, t_s - self.span_s - self._tol_s, out=w)
        if count < n:
            w[count:] = 0.0  # the ring is filled from slot 0
        m0 = float(w.sum())
        if m0 < 3.0:
            return self.qdd_rad_s2
        np.subtract(self._t, np.dot(w, self._t) / m0, out=x)
        x *= w  # 0 outside the window (w is 0 or 1), so sum_j w_j x_j^k = sum_j x_j^k
        x2 = x * x
        m1, m2 = float(np.dot(w, x)), float(np.dot(w, x2))
        m3, m4 = float(np.dot(x, x2)), float(np.dot(x2, x2))
        # c2 = r . sum_j w_j (1, x_j, x_j^2) q_j, r the last row of the inverse of the
        # normal matrix [[m0, m1, m2], [m1, m2, m3], [m2, m3, m4]]: its cofactors over det.
        c0, c1, c2 = m1 * m3 - m2 * m2, m1 * m2 - m0 * m3, m0 * m2 - m1 * m1
        det = m2 * c0 + m3 * c1 + m4 * c2
        r0, r1, r2 = c0 / det, c1 / det, c2 / det
        np.multiply(x, r1 + r2 * x, out=x)
        x += r0
        x *= 2.0 * w  # acceleration = 2 c2
        np.dot(x, self._q, out=self.qdd_rad_s2)
        return self.qdd_rad_s2
