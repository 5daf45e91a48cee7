"""The limb-target schedule of a plan against its closed forms (app.control.plan_schedule)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.control.plan_schedule import (
    CUBIC_PEAK_RATE,
    limb_target_series,
    limb_targets_rad,
    peak_rate_rad_s,
)
from app.types.plan import Approach, Plan, PlanStep

N = 6
REST = np.tile([0.0, 0.35, 1.22], N)
A = np.full(3 * N, 0.5)
B = np.full(3 * N, -0.25)
STILL = Approach((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _plan(*steps: PlanStep) -> Plan:
    return Plan("t", "", STILL, tuple(steps), "itokawa")


def test_linear_ramp_is_the_straight_line_and_holds_after():
    """A linear step from rest reaches q = rest + (target - rest) s, then holds the target;
    before it starts the targets are the rest posture."""
    plan = _plan(PlanStep(1.0, 2.0, tuple(A), "linear"))
    np.testing.assert_allclose(limb_targets_rad(plan, 0.5, REST), REST)
    for t in (1.0, 1.5, 2.0, 2.7, 3.0):
        s = (t - 1.0) / 2.0
        np.testing.assert_allclose(limb_targets_rad(plan, t, REST), REST + (A - REST) * s)
    np.testing.assert_allclose(limb_targets_rad(plan, 9.0, REST), A)


@given(st.floats(0.0, 1.0))
def test_cubic_ramp_closed_form(s: float):
    """sigma(s) = 3 s^2 - 2 s^3 between the previous step's end and this step's target."""
    plan = _plan(PlanStep(0.0, 1.0, tuple(A), "cubic"), PlanStep(1.0, 0.5, tuple(B), "cubic"))
    q = limb_targets_rad(plan, 1.0 + 0.5 * s, REST)
    np.testing.assert_allclose(q, A + (B - A) * (3 * s**2 - 2 * s**3), atol=1e-12)


def test_cubic_peak_rate_is_one_and_a_half_times_the_mean():
    """The cubic's fastest rate (mid-ramp) is 1.5 |dq| / T, as peak_rate_rad_s says, and its
    end rates are zero."""
    T = 0.8
    plan = _plan(PlanStep(0.0, T, tuple(A), "cubic"))
    t = np.linspace(0.0, T, 8001)
    rate = np.gradient(limb_target_series(plan, t, REST), t, axis=0)
    want = peak_rate_rad_s(plan.steps[0], REST)
    np.testing.assert_allclose(np.abs(rate).max(axis=0), want, rtol=1e-4)
    np.testing.assert_allclose(want, CUBIC_PEAK_RATE * np.abs(A - REST) / T)
    assert np.abs(rate[[0, -1]]).max() < 1e-3 * want.max()


def test_hold_jumps_and_a_gap_holds_the_previous_target():
    """'hold' is at its target from its start; between steps the last target is held."""
    plan = _plan(PlanStep(0.0, 1.0, tuple(A), "linear"), PlanStep(3.0, 1.0, tuple(B), "hold"))
    np.testing.assert_allclose(limb_targets_rad(plan, 2.5, REST), A)
    np.testing.assert_allclose(limb_targets_rad(plan, 3.0, REST), B)
    assert np.isinf(peak_rate_rad_s(plan.steps[1], A)).all()


def test_series_equals_pointwise():
    """The vectorized series and the one-time function agree everywhere."""
    plan = _plan(PlanStep(0.2, 1.0, tuple(A), "cubic"), PlanStep(1.2, 0.3, tuple(B), "linear"))
    t = np.linspace(-0.5, 2.0, 101)
    series = limb_target_series(plan, t, REST)
    for i, ti in enumerate(t):
        np.testing.assert_array_equal(series[i], limb_targets_rad(plan, float(ti), REST))


def test_duration_is_the_horizon_or_the_last_step():
    """Plan.duration_s: the horizon when given, else the end of the last step."""
    plan = _plan(PlanStep(0.0, 1.0, tuple(A), "linear"), PlanStep(1.5, 0.5, tuple(B), "cubic"))
    assert plan.duration_s == pytest.approx(2.0)
    assert Plan("t", "", STILL, plan.steps, "itokawa", horizon_s=10.0).duration_s == 10.0
