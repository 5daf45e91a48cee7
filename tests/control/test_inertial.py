"""Inertial compensation from the measured arm motion, and the servo inverse feed-forward."""

from __future__ import annotations

import numpy as np
import pytest

from app import config
from app.control.inertial import InertialCompensation
from app.control.tracking import ServoInverse
from app.control.wrench import inertial_wrench_W
from app.model.pa10 import PA10Kinematics
from app.model.servo import servo_natural_frequency
from tests.control.servo_ode import servo_cycle

DT = 1e-3


def _frames():
    cfg = config.load("astro_landing")
    kin = PA10Kinematics.from_config(cfg.arm)
    frames = kin.chain(np.deg2rad(cfg.arm.home_deg))
    return frames, frames.T_W_F.p + np.array([0.0, 0.0, -0.1])


@pytest.mark.parametrize("delay, window", [(0, 1), (3, 1), (3, 3), (4, 5), (1, 7)])
def test_inertial_wrench_is_the_one_of_the_sample_instant(delay: int, window: int) -> None:
    """Joint rates rising as t^2 (the acceleration a ramp): the wrench added at cycle k is
    m_p times the acceleration of cycle k - delay (the window's centre on the sample's
    instant while the window fits in the delay)."""
    frames, p_B = _frames()
    J = PA10Kinematics.jacobian_from_chain(frames, p_B)
    direction = np.array([0.1, -0.2, 0.3, 0.05, -0.4, 0.2, 0.1])
    comp = InertialCompensation(DT, 4.62, delay, window)
    r = np.array([0.0, 0.01, -0.05])
    out = [comp.step(J, direction * (k * DT) ** 2, r) for k in range(40)]
    k = 30
    lag = max(delay - (window - 1) // 2, 0)
    # mean acceleration over the window ending at k - lag: d/dt (t^2) = 2 t at its centre
    t_mid = (k - lag - window / 2) * DT
    a = J @ (2 * t_mid * direction)
    np.testing.assert_allclose(out[k], inertial_wrench_W(4.62, r, a[:3], a[3:]), atol=1e-12)
    assert not np.any(out[0])


def _servo_velocity(u: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    """The servo's velocity at the end of each cycle for u held over it."""
    s, out = np.zeros(3), []
    for uk in u:
        s = servo_cycle(s, float(uk), omega, zeta, DT)
        out.append(s[1])
    return np.array(out)


def test_servo_inverse_removes_the_servo_lag() -> None:
    """Commanding v + w (the servo model's inverse on the acceleration) makes the servo's
    velocity follow a 10 Hz virtual velocity ten times closer than commanding v alone."""
    cfg = config.load("astro_landing")
    omega, zeta = servo_natural_frequency(cfg), cfg.arm.servo.damping_ratio
    t = np.arange(2000) * DT
    v = 0.1 * np.sin(2 * np.pi * 10 * t)
    a = np.r_[np.diff(v), 0.0] / DT  # a(k) takes v(k) to v(k+1), as the virtual body steps
    inv = ServoInverse(DT, omega, zeta)
    u_ff = v + np.array([inv.step(np.full(6, ak))[0] for ak in a])
    late = slice(1000, None)  # the servo's velocity at the end of each cycle against v
    err_plain = np.abs(_servo_velocity(v, omega, zeta)[late] - v[late])
    err_ff = np.abs(_servo_velocity(u_ff, omega, zeta)[late] - v[late])
    assert err_ff.max() < 0.1 * err_plain.max()
