"""Damping ratio and period: estimator against exact closed-form signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.analysis.response import closed_form_metrics, damped_response_metrics, window_needed_s
from app.errors import EmulatorError


def free_response(
    m: float,
    K: float,
    C: float,
    t: np.ndarray,
    x0: float = 0.0,
    v0: float = 0.1,
    offset: float = 0.0,
) -> np.ndarray:
    """Exact free response of m x'' + C x' + K x = 0 (via the matrix exponential)."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-K / m, -C / m]])
    h = float(t[1] - t[0])
    Phi = expm(A * h)
    s = np.array([x0, v0])
    out = np.empty(t.size)
    for i in range(t.size):
        out[i] = s[0]
        s = Phi @ s
    return out + offset


@pytest.mark.parametrize(
    ("m", "K", "C"),
    [(6.0, 200.0, 4.0), (6.0, 200.0, 25.0), (2.0, 50.0, 0.5), (6.0, 0.01, 0.1)],
)
def test_estimate_within_half_percent_on_exact_signals(m: float, K: float, C: float) -> None:
    """On exact underdamped responses the measured zeta and period are within 0.5 %."""
    zeta, period = closed_form_metrics(m, K, C)
    assert period is not None
    t = np.arange(0.0, 3.0 * period, period / 2000.0)
    x = free_response(m, K, C, t, offset=0.3)
    z_est, p_est = damped_response_metrics(t, x)
    assert p_est == pytest.approx(period, rel=5e-3)
    assert z_est == pytest.approx(zeta, rel=5e-3)


def test_overdamped_fit_gives_zeta_and_no_period() -> None:
    """An overdamped response (the paper's case 3) gives zeta > 1 within 0.5 % and no period."""
    m, K, C = 6.0, 2.0, 60.0
    zeta, period = closed_form_metrics(m, K, C)
    assert period is None and zeta > 1.0
    t = np.arange(0.0, 40.0, 0.01)
    z_est, p_est = damped_response_metrics(t, free_response(m, K, C, t))
    assert p_est is None
    assert z_est == pytest.approx(zeta, rel=5e-3)


def test_closed_form_values() -> None:
    """zeta = C / (2 sqrt(m K)), T = 2 pi / (wn sqrt(1 - zeta^2)); K = 0 has no period."""
    zeta, period = closed_form_metrics(4.0, 100.0, 8.0)
    assert zeta == pytest.approx(0.2)
    assert period == pytest.approx(2 * math.pi / (5.0 * math.sqrt(0.96)))
    assert closed_form_metrics(4.0, 0.0, 1.0).period_s is None
    with pytest.raises(EmulatorError):
        closed_form_metrics(0.0, 1.0, 1.0)


def test_window_needed_is_the_slowest_time_constant_or_two_periods() -> None:
    """Overdamped: 1 / min|Re s| of m s^2 + C s + K (case 3: 29.75 s); oscillating: the
    shorter of that and two damped periods; a pole at 0 (K = 0) is never resolved."""
    m = 14.62
    s_slow = (-60 + math.sqrt(60**2 - 4 * m * 2)) / (2 * m)
    assert window_needed_s(m, 2.0, 60.0) == pytest.approx(-1 / s_slow, rel=1e-9)
    zeta, period = closed_form_metrics(m, 200.0, 4.0)
    assert period is not None
    assert window_needed_s(m, 200.0, 4.0) == pytest.approx(2 * period, rel=1e-9)
    assert window_needed_s(m, 200.0, 25.0) == pytest.approx(2 * m / 25.0, rel=1e-9)
    assert math.isinf(window_needed_s(m, 0.0, 1.0))


@pytest.mark.parametrize(
    ("preset", "resolved"),
    [
        ("impedance_case1", True),
        ("impedance_case2", True),
        ("impedance_case3", True),
        ("impedance_case4", False),
    ],
)
def test_impedance_presets_run_long_enough_to_resolve_their_poles(preset, resolved) -> None:
    """Cases 1-3 run long enough after the pulse for their poles; case 4 (a 292 s time
    constant, beyond the arm's workspace) is the drift demo and is reported unresolved."""
    from app.config import load
    from app.model.emulated import emulated_body

    cfg = load(preset)
    pulse = cfg.experiment.pulse
    assert pulse is not None
    window = cfg.experiment.duration_s - pulse.start_s - pulse.duration_s
    c = cfg.controller
    needed = window_needed_s(emulated_body(cfg).mass_kg, c.K[2], c.C[2])
    assert (window >= needed) is resolved
