"""The joint servo as an ODE, integrated independently of the code under test."""

from __future__ import annotations

import numpy as np

SUBSTEPS = 20
"""RK4 steps per control cycle."""


def servo_cycle(state: np.ndarray, u: float, omega: float, zeta: float, dt: float) -> np.ndarray:
    """(x, v, integral of u) after one cycle of the PI servo J q'' = kp (int u - q) +
    kv (u - q') (J = 1, kp = omega^2, kv = 2 zeta omega), u held over the cycle (RK4)."""
    kp, kv, h = omega * omega, 2 * zeta * omega, dt / SUBSTEPS

    def f(s: np.ndarray) -> np.ndarray:
        return np.array([s[1], kp * (s[2] - s[0]) + kv * (u - s[1]), u])

    s = state
    for _ in range(SUBSTEPS):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s
