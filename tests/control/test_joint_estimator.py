"""The joint-acceleration smoother against closed forms: exact on quadratics, unbiased and
as noisy as its weights say on quantized angles."""

from __future__ import annotations

import numpy as np
import pytest

from app.control.joint_estimator import (
    MIN_HALF_WIDTH,
    JointAccelerationSmoother,
    quadratic_acceleration_weights,
    smoother_half_width,
)

DT = 1e-3
RES = 6e-6


def test_weights_annihilate_lines_and_read_quadratics() -> None:
    """sum w = 0, sum w j = 0 and sum w (j dt)^2 / 2 = 1: exact second derivative."""
    for h in (1, 5, 10, 20):
        w = quadratic_acceleration_weights(h, DT)
        t = np.arange(-h, h + 1) * DT
        assert w.sum() == pytest.approx(0.0, abs=1e-6)
        assert w @ t == pytest.approx(0.0, abs=1e-9)
        assert w @ (t * t / 2.0) == pytest.approx(1.0, rel=1e-12)


def test_constant_acceleration_is_read_exactly_h_cycles_late() -> None:
    """q = q0 + v t + a t^2 / 2 per joint: after 2h+1 cycles the estimate is a (zero lag at
    the window's centre), and 0 before the window is full."""
    sm = JointAccelerationSmoother(DT, 10)
    a = np.linspace(-2.0, 2.0, 7)
    for k in range(40):
        t = k * DT
        out = sm.update(0.3 + 0.1 * t + 0.5 * a * t * t, t)
        if k < 20:
            np.testing.assert_array_equal(out, 0.0)
    np.testing.assert_allclose(out, a, rtol=1e-6, atol=1e-6)


def test_ramp_then_brake_is_centred() -> None:
    """A joint coasting at 0.1 rad/s that brakes at 3 rad/s^2 from t_b: the estimate h cycles
    late follows the true acceleration at t - h dt (0 before, -3 once the window is past)."""
    h = 10
    sm = JointAccelerationSmoother(DT, h)
    t_b = 0.05
    for k in range(120):
        t = k * DT
        q = 0.1 * t - (1.5 * (t - t_b) ** 2 if t > t_b else 0.0)
        est = sm.update(np.full(7, q), t)[0]
        t_est = t - h * DT
        if t_est + h * DT < t_b and k >= 2 * h:
            assert est == pytest.approx(0.0, abs=1e-6)
        if t_est - h * DT > t_b:
            assert est == pytest.approx(-3.0, rel=1e-6)


def test_quantized_constant_velocity_is_unbiased_with_the_predicted_noise() -> None:
    """A constant-velocity joint read through 6e-6 rad encoders: mean estimate 0 (no bias)
    and standard deviation about sigma_q sqrt(sum w^2), sigma_q = r / sqrt(12)."""
    h = 10
    sm = JointAccelerationSmoother(DT, h)
    rng = np.random.default_rng(1)
    v = rng.uniform(-0.3, 0.3, 7)
    q0 = rng.uniform(-1.0, 1.0, 7)
    est = []
    for k in range(6000):
        q = np.rint((q0 + v * k * DT) / RES) * RES
        out = sm.update(q, k * DT)
        if k > 2 * h:
            est.append(out.copy())
    e = np.array(est)
    sigma = RES / np.sqrt(12.0) * np.sqrt(np.sum(quadratic_acceleration_weights(h, DT) ** 2))
    assert abs(e.mean()) < 0.05 * sigma
    assert e.std() == pytest.approx(sigma, rel=0.25)
    assert e.std() < 0.03  # rad/s^2: ~0.1 N of a 4.6 kg payload at a 1 m lever


def test_reset_forgets_the_window() -> None:
    """After reset the estimate is 0 until a new window is full."""
    sm = JointAccelerationSmoother(DT, 2)
    for k in range(10):
        sm.update(np.full(7, (k * DT) ** 2), k * DT)
    sm.reset()
    np.testing.assert_array_equal(sm.update(np.ones(7), 1.0), 0.0)


def test_bad_window_is_refused() -> None:
    """A half-width below 1 is refused with the allowed values."""
    with pytest.raises(ValueError, match="half_width >= 1"):
        JointAccelerationSmoother(DT, 0)


def test_repeated_and_slower_samples_give_the_same_acceleration() -> None:
    """A driver that repeats each state for two cycles (the PA10's 2 ms servo cycle under
    a 1 kHz loop) gives the constant acceleration of q = a t^2 / 2 as one-per-cycle does:
    repeats are ignored and the fit is in the samples' own times."""
    a = np.linspace(-1.0, 1.0, 7)
    sm = JointAccelerationSmoother(DT, 10)
    for k in range(60):
        t_sample = 2 * DT * (k // 2)  # a new state every other cycle, repeated between
        out = sm.update(0.5 * a * t_sample**2, t_sample)
    np.testing.assert_allclose(out, a, rtol=1e-6, atol=1e-6)


def test_half_width_follows_the_sensor_delay_above_the_minimum() -> None:
    """h = max(D, MIN_HALF_WIDTH): the window is centred on the wrench sample's instant once
    the delay reaches the minimum, MIN_HALF_WIDTH - D cycles older below it."""
    assert [smoother_half_width(d) for d in (0, 1, MIN_HALF_WIDTH, 10, 20)] == [
        MIN_HALF_WIDTH,
        MIN_HALF_WIDTH,
        MIN_HALF_WIDTH,
        10,
        20,
    ]


def test_cubic_motion_is_read_at_the_window_centre() -> None:
    """q = t^3: the estimate after sample t is 6 (t - h dt), the acceleration h cycles back
    (a symmetric quadratic fit is exact for cubics at its centre); this is the lag the mass
    bound models (app.control.mass_stability.smoothed_response)."""
    h = 5
    sm = JointAccelerationSmoother(DT, h)
    for k in range(30):
        t = k * DT
        out = sm.update(np.full(7, t**3), t)
    np.testing.assert_allclose(out, 6.0 * (29 - h) * DT, rtol=1e-6)


def test_tip_smoother_reads_the_centripetal_acceleration_j_qdd_misses() -> None:
    """Joints turning at constant rates (qdd = 0, so J qdd = 0): the smoother over B's
    position (the force predictor's) reads B's true acceleration J' qd, h cycles back (to
    the central difference of the fk positions), not zero."""
    from app.config import load
    from app.control.emulation import EmulationController, tip_estimator_from_config

    cfg = load("astro_landing", ["sensor.delay_s=0.01"])
    ctl = EmulationController(cfg)
    est = tip_estimator_from_config(cfg)
    assert est is not None and est.half_width == 10
    dt, q0 = cfg.loop.dt, np.radians(cfg.arm.home_deg)
    qd = np.array([0.05, -0.1, 0.08, 0.15, -0.05, 0.1, 0.0])
    p = lambda t: ctl.poses(q0 + qd * t).T_W_B.p  # noqa: E731
    for k in range(40):
        a = est.update(p(k * dt), k * dt)
    t_c = 29 * dt  # the window's centre, h cycles before the last sample
    true_a = (p(t_c + dt) - 2.0 * p(t_c) + p(t_c - dt)) / dt**2
    assert np.linalg.norm(true_a) > 0.005  # J' qd is there
    np.testing.assert_allclose(a, true_a, atol=2e-4 * np.linalg.norm(true_a) + 1e-7)
