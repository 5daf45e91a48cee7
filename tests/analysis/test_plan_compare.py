"""Predicted against executed: the comparison maths on constructed trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.analysis.plan_compare import Track, attitude_error_rad, compare
from app.maths.rotations import quat_exp


def _track(t: np.ndarray, p: np.ndarray, v: np.ndarray, yaw: np.ndarray) -> Track:
    q = np.stack([quat_exp([0.0, 0.0, a]) for a in yaw])
    w = np.zeros((len(t), 3))
    w[:, 2] = np.gradient(yaw, t)
    return Track(t, p, q, v, w)


def _line(t: np.ndarray, v_m_s: float, yaw_rate: float, offset_m: float = 0.0) -> Track:
    p = np.zeros((len(t), 3))
    p[:, 2] = offset_m + v_m_s * t
    v = np.zeros((len(t), 3))
    v[:, 2] = v_m_s
    return _track(t, p, v, yaw_rate * t)


def test_a_constant_offset_gives_its_rms_and_max() -> None:
    """Executed 1 cm above the prediction everywhere: position RMS = max = 1 cm; no
    velocity or attitude error."""
    t = np.linspace(0.0, 2.0, 201)
    pred, exe = _line(t, -0.03, 0.0), _line(t, -0.03, 0.0, offset_m=0.01)
    c = compare(pred, exe, (0.5, None), (0.5, None))
    assert c.position_m.rms == pytest.approx(0.01) and c.position_m.max == pytest.approx(0.01)
    assert c.velocity_m_s.max == pytest.approx(0.0, abs=1e-15)
    assert c.attitude_rad.max == pytest.approx(0.0, abs=1e-12)
    assert c.touchdown.error_s == pytest.approx(0.0) and c.liftoff.error_s is None


def test_a_linear_drift_gives_the_closed_form_rms() -> None:
    """A velocity error dv makes |dp| = dv t: RMS over [0, T] is dv T / sqrt(3) (on a
    fine grid), max dv T; an executed run on another grid is interpolated."""
    t_p = np.linspace(0.0, 3.0, 3001)
    t_e = np.linspace(-0.1, 3.2, 997)
    pred, exe = _line(t_p, 0.0, 0.0), _line(t_e, 0.002, 0.0)
    c = compare(pred, exe, (None, None), (None, None))
    assert c.position_m.max == pytest.approx(0.006, rel=1e-9)
    assert c.position_m.rms == pytest.approx(0.006 / math.sqrt(3.0), rel=1e-3)
    assert c.velocity_m_s.rms == pytest.approx(0.002)
    assert c.t_common_s == (0.0, 3.0) and c.samples == 3001


def test_the_attitude_error_is_the_relative_rotation_angle() -> None:
    """A yaw rate error of 0.1 rad/s over 2 s: max attitude error 0.2 rad, angular velocity
    error 0.1 rad/s; q and -q are the same attitude."""
    t = np.linspace(0.0, 2.0, 401)
    c = compare(_line(t, 0.0, 0.3), _line(t, 0.0, 0.4), (None, None), (None, None))
    assert c.attitude_rad.max == pytest.approx(0.2, rel=1e-9)
    assert c.angular_velocity_rad_s.rms == pytest.approx(0.1, rel=1e-6)
    q = np.array([quat_exp([0.3, -0.2, 0.1])])
    assert attitude_error_rad(q, -q)[0] == pytest.approx(0.0, abs=1e-12)
    assert attitude_error_rad(q, np.array([[1.0, 0, 0, 0]]))[0] == pytest.approx(math.sqrt(0.14))


def test_event_errors_and_velocity_after_touchdown() -> None:
    """Touchdown 12 ms late, lift-off 30 ms early; the rebound read at each run's own
    lift-off: 0.02 vs 0.021 m/s gives a 5 % relative error."""
    t = np.linspace(0.0, 4.0, 4001)

    def bounce(v_up: float, t_lift: float) -> Track:
        v = np.zeros((len(t), 3))
        v[:, 2] = np.where(t < 1.0, -0.03, np.where(t < t_lift, 0.0, v_up))
        p = np.zeros((len(t), 3))
        p[:, 2] = np.concatenate(([0.0], np.cumsum(v[1:, 2] * np.diff(t))))
        return _track(t, p, v, np.zeros(len(t)))

    pred, exe = bounce(0.02, 1.5), bounce(0.021, 1.47)
    c = compare(pred, exe, (1.0, 1.5), (1.012, 1.47))
    assert c.touchdown.error_s == pytest.approx(0.012)
    assert c.liftoff.error_s == pytest.approx(-0.03)
    vat = c.velocity_after_touchdown
    assert vat.rule == "at lift-off"
    assert vat.speed_predicted_m_s == pytest.approx(0.02)
    assert vat.relative_error == pytest.approx(0.05, rel=1e-6)
    none = compare(pred, exe, (None, None), (1.0, None))
    assert none.velocity_after_touchdown.relative_error is None
    assert none.touchdown.error_s is None
