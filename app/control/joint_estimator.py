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
"""

from __future__ import annotations

import numpy as np

N_JOINTS = 7
MIN_HALF_WIDTH = 5
"""Smallest half-width h of the window [cycles]: below it quantization noise dominates."""


def quadratic_acceleration_weights(half_width: int, dt: float) -> np.ndarray:
    """(2h+1,) weights w_j, oldest first, giving the second derivative of the least-squares
    quadratic through 2h+1 equally spaced samples at the window's centre [1/s^2]."""
    if half_width < 1 or not dt > 0.0:
        raise ValueError(f"half_width >= 1 and dt > 0 needed, got {half_width}, {dt}")
    j = np.arange(-half_width, half_width + 1, dtype=float)
    c = j * j - np.mean(j * j)
    return 2.0 * c / (dt * dt * np.sum(c * c))


class JointAccelerationSmoother:
    """Joint accelerations ``half_width`` cycles ago from the last 2h+1 encoder angles."""

    def __init__(self, dt: float, half_width: int) -> None:
        """dt: control period [s]. half_width: h [cycles] (>= 1); the estimate is h old."""
        self.half_width = int(half_width)
        self.weights = quadratic_acceleration_weights(self.half_width, dt)
        n = len(self.weights)
        self._ring = np.zeros((n, N_JOINTS))
        self._head = 0
        self._count = 0
        self._w = np.zeros(n)
        self.qdd_rad_s2 = np.zeros(N_JOINTS)
        """(7,) joint accelerations at t - half_width dt [rad/s^2] (0 until the window
        is full)."""

    def reset(self) -> None:
        """Forget the window (the next 2h+1 cycles read 0)."""
        self._count = 0
        self._head = 0
        self.qdd_rad_s2[:] = 0.0

    def update(self, q_rad: np.ndarray) -> np.ndarray:
        """Add this cycle's encoder angles [rad] (7,); the accelerations h cycles ago."""
        n = len(self._ring)
        self._ring[self._head] = q_rad
        self._head = (self._head + 1) % n
        self._count = min(self._count + 1, n)
        if self._count < n:
            return self.qdd_rad_s2
        # slot head is now the oldest sample: rotate the weights onto the ring's order
        self._w[self._head :] = self.weights[: n - self._head]
        self._w[: self._head] = self.weights[n - self._head :]
        np.dot(self._w, self._ring, out=self.qdd_rad_s2)
        return self.qdd_rad_s2
