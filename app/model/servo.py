"""The arm's joint velocity servo as the controller and the simulator both model it."""

from __future__ import annotations

import numpy as np

from app.config import Config


def servo_natural_frequency(cfg: Config) -> float:
    r"""Natural frequency :math:`\omega_n` [rad/s] giving the closed loop
    :math:`H(s) = (2\zeta\omega_n s + \omega_n^2)/(s^2 + 2\zeta\omega_n s + \omega_n^2)` its -3 dB
    point at ``arm.servo.bandwidth_hz``: :math:`|H(j\Omega)|^2 = 1/2` at
    :math:`x = \Omega^2/\omega_n^2 = 1 + 2\zeta^2 + \sqrt{(1 + 2\zeta^2)^2 + 1}`."""
    zeta = cfg.arm.servo.damping_ratio
    x = 1.0 + 2.0 * zeta**2 + np.sqrt((1.0 + 2.0 * zeta**2) ** 2 + 1.0)
    return 2.0 * np.pi * cfg.arm.servo.bandwidth_hz / np.sqrt(x)
