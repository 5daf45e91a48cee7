"""Admittance controller: eq. (1)-(3) against closed forms, stability, rotations."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from app.control.admittance import (
    AdmittanceController,
    AdmittanceParams,
    check_stable,
    ramp_params,
    spectral_radius,
    update_matrices,
)
from app.errors import ControllerError
from app.maths.rotations import quat_exp, quat_mul

DT = 1e-3
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def params(m: float = 1.0, K: float = 0.0, C: float = 0.0) -> AdmittanceParams:
    return AdmittanceParams(m=[m] * 6, K=[K] * 6, C=[C] * 6)


def msd_response(
    m: float, K: float, C: float, x0: float, v0: float, q: float, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Textbook solution of m x'' + C x' + K x = q (constant q): (x(t), v(t))."""
    if K == 0.0 and C == 0.0:
        return x0 + v0 * t + q * t**2 / (2 * m), v0 + q * t / m
    if K == 0.0:
        b, v_inf = C / m, q / C
        e = np.exp(-b * t)
        return x0 + v_inf * t + (v0 - v_inf) * (1 - e) / b, v_inf + (v0 - v_inf) * e
    y0, wn = x0 - q / K, math.sqrt(K / m)
    zeta = C / (2 * math.sqrt(K * m))
    if zeta < 1.0:
        s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
        B = (v0 + s * y0) / wd
        e, c, sn = np.exp(-s * t), np.cos(wd * t), np.sin(wd * t)
        y = e * (y0 * c + B * sn)
        v = e * ((B * wd - s * y0) * c - (s * B + y0 * wd) * sn)
    elif zeta == 1.0:
        D = v0 + wn * y0
        e = np.exp(-wn * t)
        y, v = (y0 + D * t) * e, (D - wn * (y0 + D * t)) * e
    else:
        r1 = -wn * (zeta - math.sqrt(zeta**2 - 1))
        r2 = -wn * (zeta + math.sqrt(zeta**2 - 1))
        A = (v0 - r2 * y0) / (r1 - r2)
        B = y0 - A
        y = A * np.exp(r1 * t) + B * np.exp(r2 * t)
        v = r1 * A * np.exp(r1 * t) + r2 * B * np.exp(r2 * t)
    return q / K + y, v


CASES = {
    "underdamped": (2.0, 50.0, 1.0),
    "critical": (1.0, 4.0, 4.0),
    "overdamped": (0.5, 2.0, 10.0),
    "free_damped": (3.0, 0.0, 2.0),
    "ballistic": (6.0, 0.0, 0.0),
}


@pytest.mark.parametrize("axis", range(6))
@pytest.mark.parametrize("case", sorted(CASES))
def test_exact_matches_closed_form(case: str, axis: int) -> None:
    """The ZOH step reproduces the continuous response to a constant q to 1e-9 on every axis."""
    m, K, C = CASES[case]
    q, v0, n = 0.3 * m, -0.2, 3000
    ctl = AdmittanceController(params(m, K, C), DT, "exact")
    twist0 = np.zeros(6)
    twist0[axis] = v0
    ctl.reset(np.zeros(3), IDENTITY, twist0)
    wrench = np.zeros(6)
    wrench[axis] = q
    dx, v = np.empty(n), np.empty(n)
    for i in range(n):
        s = ctl.step(wrench)
        dx[i], v[i] = s.dx[axis], s.v_W[axis]
    x_ref, v_ref = msd_response(m, K, C, 0.0, v0, q, DT * np.arange(1, n + 1))
    assert np.max(np.abs(dx - x_ref)) < 1e-9
    assert np.max(np.abs(v - v_ref)) < 1e-9
    assert np.max(np.abs(np.delete(s.dx, axis))) == 0.0


@pytest.mark.parametrize("rotation", [False, True])
def test_explicit_is_eq3_by_hand(rotation: bool) -> None:
    """The explicit form is eq. (3) plus dx_n = dx_{n-1} + dt v_n, to 1e-12, step by step."""
    m = np.array([6.0, 5.0, 4.0, 0.3, 0.4, 0.5])
    K = np.array([0.0, 20.0, 300.0, 0.0, 0.0, 2.0])
    C = np.array([0.1, 3.0, 10.0, 0.1, 0.2, 0.3])
    ctl = AdmittanceController(AdmittanceParams(m, K, C), DT, "explicit", rotation=rotation)
    v = np.array([0.1, -0.13, 0.05, 0.0, 0.0, 0.4 if rotation else 0.0])
    ctl.reset(np.zeros(3), IDENTITY, v)
    dx = np.zeros(6)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        q = rng.normal(size=6)
        q[3:5] = 0.0  # rotation about z only: per-axis linear, no composition effects
        if not rotation:
            q[5] = 0.0
        state = ctl.step(q)
        v = DT / m * (q - K * dx) + (1 - DT * C / m) * v
        dx = dx + DT * v
        np.testing.assert_allclose(state.v_W, v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(state.dx, dx, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("K", "C", "why"),
    [(0.0, 0.0, "undamped"), (5e6, 0.01, "stiffness is too large"), (1.0, 0.0, "undamped")],
)
def test_unstable_explicit_refused(K: float, C: float, why: str) -> None:
    """Explicit parameters with spectral radius >= 1 are refused, naming axis and the fix."""
    p = AdmittanceParams(m=[1.0] * 6, K=[0.0, 0.0, K, 0.0, 0.0, 0.0], C=[1.0, 1.0, C, 1, 1, 1])
    with pytest.raises(ControllerError) as err:
        AdmittanceController(p, DT, "explicit")
    msg = str(err.value)
    assert "axis 2 (z)" in msg and "spectral radius" in msg and why in msg
    assert "controller.discretization: exact" in msg
    AdmittanceController(p, DT, "exact")  # the exact form takes the same parameters


def test_paper_footnote_parameters_accepted() -> None:
    """The paper's C = 0.1 with K = 0 passes the explicit stability check; C = 0 does not."""
    check_stable(AdmittanceParams([6.0] * 6, [0.0] * 6, [0.1] * 6), DT, "explicit")
    rho = spectral_radius(AdmittanceParams([6.0] * 6, [0.0] * 6, [0.0] * 6), DT, "explicit")
    assert np.all(rho == 1.0)


ULPS = 4 * np.finfo(float).eps
"""The float rounding allowed on each input and on the output (4 ulps)."""


def _radius_mp(
    m: float, K: float, C: float, disc: str, moved: tuple[float, float, float] = (0, 0, 0)
) -> mpmath.mpf:
    r"""The spectral radius from the closed form, in 80-digit arithmetic from the exact
    float inputs (``moved``: relative changes of m, K, C): explicit, the largest
    \|lambda\| of eq. (3)'s matrix [[1 - dt^2 K/m, dt (1 - dt C/m)], [-dt K/m, 1 - dt C/m]]
    from lambda^2 - tr lambda + det = 0; exact, exp(dt max Re s) over the roots of
    m s^2 + C s + K = 0. With K = 0 the position mode (lambda = 1) is left out, as
    spectral_radius does."""
    with mpmath.workdps(80):
        m_, K_, C_ = (
            mpmath.mpf(x) * (1 + mpmath.mpf(e)) for x, e in zip((m, K, C), moved, strict=True)
        )
        dt = mpmath.mpf(DT)
        if disc == "exact":
            if K == 0.0:
                return mpmath.exp(-dt * C_ / m_)
            root = mpmath.sqrt(C_ * C_ - 4 * K_ * m_)  # imaginary when underdamped
            return mpmath.exp(dt * mpmath.re((-C_ + root) / (2 * m_)))
        s_ = 1 - dt * C_ / m_
        if K == 0.0:
            return abs(s_)
        tr, det = 1 - dt * dt * K_ / m_ + s_, s_
        root = mpmath.sqrt(tr * tr - 4 * det)
        return max(abs((tr + root) / 2), abs((tr - root) / 2))


# Gains are 0 or at least 1e-3 (N/m, N s/m): then the decay per step 1 - rho is 0 or
# >= ~1e-8, so the float rounding of rho near 1 (~1e-15) is < 1e-7 of it and a law off
# by any factor fails. Below that, 1 - rho is under the float resolution of rho and any
# law giving rho ~ 1 would pass (as the eigenvalue check before did); such gains are no
# spring and no damper at all.
@settings(max_examples=100, deadline=None)
@given(
    m=st.floats(0.05, 20.0),
    K=st.floats(1e-3, 2000.0) | st.just(0.0),
    C=st.floats(1e-3, 50.0) | st.just(0.0),
    disc=st.sampled_from(["exact", "explicit"]),
)
def test_spectral_radius_matches_the_closed_form(m: float, K: float, C: float, disc: str) -> None:
    """spectral_radius's decay per step 1 - rho equals the closed form's (80 digits) to
    what rounding its inputs and output by 4 ulps can change, which is < 1e-4 of it."""
    rho = float(spectral_radius(params(m, K, C), DT, disc)[0])  # type: ignore[arg-type]
    ref = _radius_mp(m, K, C, disc)
    # how far the closed form moves with an input rounded (near critical damping the
    # radius is the square root of a discriminant near 0), plus rho's own rounding
    moves = [tuple(e * ULPS * (i == j) for j in range(3)) for i in range(3) for e in (-1, 1)]
    sensitivity = max(abs(_radius_mp(m, K, C, disc, mv) - ref) for mv in moves)  # type: ignore[arg-type]
    tol = float(sensitivity) + ULPS * max(1.0, float(ref))
    decay, decay_ref = 1.0 - rho, 1 - ref
    assert abs(decay - decay_ref) <= tol, (decay, float(decay_ref), tol)
    assert decay_ref == 0 or tol <= 1e-4 * abs(decay_ref), "a wrong law could pass here"


def test_ballistic_momentum_exact() -> None:
    """With K = C = 0 and no input, m v stays constant bit for bit and dx grows linearly."""
    m = np.array([6.0, 6.0, 6.0, 0.3, 0.3, 0.3])
    twist0 = np.array([0.01, -0.02, -0.13, 0.0, 0.0, 0.0])
    ctl = AdmittanceController(AdmittanceParams(m, [0.0] * 6, [0.0] * 6), DT, "exact")
    ctl.reset(np.array([0.1, 0.2, 0.9]), IDENTITY, twist0)
    for _ in range(5000):
        s = ctl.step(np.zeros(6))
        assert np.array_equal(m * s.v_W, m * twist0)
    np.testing.assert_allclose(s.dx[:3], 5.0 * twist0[:3], rtol=1e-12)
    np.testing.assert_allclose(s.p_W, [0.1 + 0.05, 0.2 - 0.1, 0.9 - 0.65], rtol=1e-12)
    assert s.t_steps == 5000


@settings(max_examples=80, deadline=None)
@given(
    m=st.lists(st.floats(0.05, 20.0), min_size=6, max_size=6),
    K=st.lists(st.floats(0.0, 5000.0) | st.just(0.0), min_size=6, max_size=6),
    C=st.lists(st.floats(0.0, 100.0) | st.just(0.0), min_size=6, max_size=6),
    twist=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
    rot_axis=st.integers(3, 5),
)
def test_energy_never_rises_without_input(
    m: list[float], K: list[float], C: list[float], twist: list[float], rot_axis: int
) -> None:
    """With q = 0 and K, C >= 0 the exact form never gains energy from one step to the next."""
    w = np.array(twist)
    if any(k > 0 for k in K[3:]):  # rotational springs: keep the rotation about one axis
        w[[a for a in (3, 4, 5) if a != rot_axis]] = 0.0
    ctl = AdmittanceController(AdmittanceParams(m, K, C), DT, "exact")
    ctl.reset(np.zeros(3), IDENTITY, w)
    e_prev = e0 = ctl.energy()
    for _ in range(300):
        ctl.step(np.zeros(6))
        e = ctl.energy()
        assert e <= e_prev + 1e-12 * e0 + 1e-300
        e_prev = e


def test_large_rotation_oblique_axis() -> None:
    """3 pi / 2 about an oblique axis at constant rate ends at exp(3 pi/2 n) with dx = -pi/2 n."""
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    n_steps, angle = 4000, 1.5 * math.pi
    omega = axis * angle / (n_steps * DT)
    quat0 = quat_exp(np.array([0.3, 0.1, -0.2]))
    ctl = AdmittanceController(params(0.3, 0.0, 0.0), DT, "exact")
    ctl.reset(np.zeros(3), quat0, np.concatenate([np.zeros(3), omega]))
    for _ in range(n_steps):
        s = ctl.step(np.zeros(6))
    expected = quat_mul(quat_exp(angle * axis), quat0)  # world-frame: left multiplication
    assert min(np.abs(s.quat_W - expected).max(), np.abs(s.quat_W + expected).max()) < 1e-10
    np.testing.assert_allclose(s.dx[3:], -0.5 * math.pi * axis, atol=1e-10)
    wrong = quat_mul(quat0, quat_exp(angle * axis))  # body-frame would differ
    assert np.abs(s.quat_W - wrong).max() > 0.1


def test_rotation_false_holds_orientation() -> None:
    """rotation=False ignores torques and angular landing velocity; orientation stays quat0."""
    quat0 = quat_exp(np.array([0.0, 0.4, 0.0]))
    ctl = AdmittanceController(params(1.0, 0.0, 0.5), DT, "explicit", rotation=False)
    ctl.reset(np.zeros(3), quat0, np.array([0, 0, 0.1, 1.0, 1.0, 1.0]))
    for _ in range(100):
        s = ctl.step(np.array([0.0, 0.0, 1.0, 5.0, 5.0, 5.0]))
    np.testing.assert_array_equal(s.quat_W, quat0)
    assert np.all(s.v_W[3:] == 0.0) and np.all(s.dx[3:] == 0.0) and s.v_W[2] > 0.1
    # a rotational C = 0 is irrelevant when rotation is off
    AdmittanceController(
        AdmittanceParams([1] * 6, [0] * 6, [1, 1, 1, 0, 0, 0]), DT, "explicit", False
    )


def test_set_params_refusal_keeps_old() -> None:
    """A refused set_params leaves params, matrices and state untouched."""
    ctl = AdmittanceController(params(6.0, 0.0, 0.1), DT, "explicit")
    old = ctl.params
    ctl.reset(np.zeros(3), IDENTITY, np.array([0, 0, -0.13, 0, 0, 0]))
    ctl.step(np.ones(6))
    before = ctl.state
    with pytest.raises(ControllerError, match=r"C\[.\]|unstable"):
        ctl.set_params(params(6.0, 0.0, 0.0))
    assert ctl.params is old and ctl.state is before
    after = ctl.step(np.ones(6))
    ref = AdmittanceController(params(6.0, 0.0, 0.1), DT, "explicit")
    ref.reset(np.zeros(3), IDENTITY, np.array([0, 0, -0.13, 0, 0, 0]))
    ref.step(np.ones(6))
    np.testing.assert_array_equal(after.v_W, ref.step(np.ones(6)).v_W)


def test_set_params_state_continuous() -> None:
    """set_params keeps dx and v; the next step is eq. (3) with the new params from them."""
    ctl = AdmittanceController(params(2.0, 10.0, 1.0), DT, "explicit")
    ctl.reset(np.zeros(3), IDENTITY, np.array([0.2, 0, 0, 0, 0, 0.1]))
    for _ in range(300):
        s0 = ctl.step(np.array([1.0, 0, 0, 0, 0, 0.05]))
    new = params(4.0, 40.0, 3.0)
    ctl.set_params(new)
    assert ctl.state is s0 and ctl.params is new
    q = np.array([1.0, 0, 0, 0, 0, 0.05])
    s1 = ctl.step(q)
    v = DT / new.m * (q - new.K * s0.dx) + (1 - DT * new.C / new.m) * s0.v_W
    np.testing.assert_allclose(s1.v_W, v, atol=1e-12)
    np.testing.assert_allclose(s1.dx, s0.dx + DT * v, atol=1e-12)


def test_params_validation_messages() -> None:
    """Bad parameters are refused with the axis named."""
    with pytest.raises(ControllerError, match=r"C\[2\] must be >= 0, got -1"):
        AdmittanceParams([1] * 6, [0] * 6, [0, 0, -1, 0, 0, 0])
    with pytest.raises(ControllerError, match=r"m\[4\] must be > 0, got 0"):
        AdmittanceParams([1, 1, 1, 1, 0, 1], [0] * 6, [0] * 6)
    with pytest.raises(ControllerError, match=r"K\[0\] must be finite"):
        AdmittanceParams([1] * 6, [math.nan] + [0] * 5, [0] * 6)
    with pytest.raises(ControllerError, match="6 entries"):
        AdmittanceParams([1] * 5, [0] * 6, [0] * 6)


def test_nonfinite_wrench_refused() -> None:
    """A NaN wrench raises and leaves the state as it was (never replaced by zero)."""
    ctl = AdmittanceController(params(1.0, 0.0, 1.0), DT)
    before = ctl.step(np.ones(6))
    with pytest.raises(ControllerError, match="not finite"):
        ctl.step(np.array([0, 0, math.nan, 0, 0, 0]))
    assert ctl.state is before and ctl.energy() == pytest.approx(0.5 * np.sum(before.v_W**2))


def test_ramp_params() -> None:
    """ramp_params blends linearly, hits both ends exactly and refuses s outside [0, 1]."""
    a, b = params(1.0, 0.0, 0.1), params(3.0, 10.0, 0.5)
    assert ramp_params(a, b, 0.0) == a and ramp_params(a, b, 1.0) == b
    mid = ramp_params(a, b, 0.5)
    assert np.allclose(mid.m, 2.0) and np.allclose(mid.K, 5.0) and np.allclose(mid.C, 0.3)
    with pytest.raises(ControllerError):
        ramp_params(a, b, 1.5)


def test_energy_value() -> None:
    """energy() is 1/2 m v^2 + 1/2 K dx^2 summed over axes."""
    ctl = AdmittanceController(params(2.0, 8.0, 0.0), DT)
    ctl.reset(np.zeros(3), IDENTITY, np.array([1.0, 0, 0, 0, 0, 0]))
    assert ctl.energy() == pytest.approx(1.0)
    s = ctl.step(np.zeros(6))
    expected = 0.5 * 2.0 * s.v_W[0] ** 2 + 0.5 * 8.0 * s.dx[0] ** 2
    assert ctl.energy() == pytest.approx(expected, rel=1e-14) and s.dx[0] > 0.0
    assert ctl.energy() == pytest.approx(1.0, rel=1e-9)  # undamped exact step conserves it


def test_states_are_snapshots() -> None:
    """A returned state keeps its values after further steps (no aliasing of internal buffers)."""
    ctl = AdmittanceController(params(1.0, 5.0, 0.5), DT)
    ctl.reset(np.zeros(3), IDENTITY, np.array([0.1, 0, 0, 0, 0, 0.2]))
    s1 = ctl.step(np.ones(6))
    saved = [a.copy() for a in (s1.p_W, s1.quat_W, s1.v_W, s1.dx)]
    s2 = ctl.step(np.ones(6))
    for a, b in zip(saved, (s1.p_W, s1.quat_W, s1.v_W, s1.dx), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(s1.v_W, s2.v_W) and s2.t_steps == 2


@settings(max_examples=60, deadline=None)
@given(
    m=st.floats(0.5, 20.0),
    m_extra=st.floats(0.0, 10.0),
    K=st.floats(0.0, 5000.0) | st.just(0.0),
    C=st.floats(0.0, 100.0) | st.just(0.0),
    q=st.floats(-50.0, 50.0),
    v0=st.floats(-1.0, 1.0),
    compiled=st.booleans(),
)
@example(m=0.5, m_extra=0.0, K=0.0, C=0.0, q=5e-324, v0=0.0, compiled=False)
def test_own_inertia_input_carries_the_steps_acceleration(
    m: float, m_extra: float, K: float, C: float, q: float, v0: float, compiled: bool
) -> None:
    """with_own_inertia's input equals q_W - m_e a with a the step's own mean acceleration
    (implicit, no lag), on every translational axis; with K = C = 0 it is q_W m/(m + m_e)."""
    p = AdmittanceParams([m] * 3 + [1.0] * 3, [K] * 3 + [0.0] * 3, [C] * 3 + [0.0] * 3)
    ctl = AdmittanceController(p, DT, "exact", compiled=compiled)
    ctl.reset(np.zeros(3), IDENTITY, np.array([v0, -v0, 0.5 * v0, 0.0, 0.0, 0.0]))
    ctl.step(np.array([q, 0.3 * q, -q, 0.0, 0.0, 0.0]))  # some dx before the checked step
    q_W = np.array([q, -q, 2.0 * q, 0.1, 0.2, 0.3])
    u = ctl.with_own_inertia(q_W, m_extra)
    v_before = ctl.state.v_W.copy()
    a = (ctl.step(u).v_W - v_before) / DT
    np.testing.assert_allclose(u[:3], q_W[:3] - m_extra * a[:3], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(u[3:], q_W[3:])
    if K == 0.0 and C == 0.0:
        # atol: below the normal floats (q = 5e-324) the two roundings differ by an ulp
        np.testing.assert_allclose(u[:3], q_W[:3] * m / (m + m_extra), rtol=1e-12, atol=1e-300)


def test_own_inertia_follows_set_params() -> None:
    """with_own_inertia after set_params uses the new parameters' step (its kept rows are
    rebuilt): bit for bit the input of a controller built with them, at the same state."""
    p1 = AdmittanceParams([2.0] * 3 + [1.0] * 3, [0.0] * 6, [0.0] * 6)
    p2 = AdmittanceParams([5.0] * 3 + [1.0] * 3, [300.0] * 3 + [0.0] * 3, [20.0] * 3 + [0.0] * 3)
    changed, fresh = AdmittanceController(p1, DT, "exact"), AdmittanceController(p2, DT, "exact")
    changed.set_params(p2)
    q_W = np.array([3.0, -1.0, 2.0, 0.1, 0.2, 0.3])
    for ctl in (changed, fresh):
        ctl.reset(np.zeros(3), IDENTITY, np.array([0.2, -0.1, 0.05, 0.0, 0.0, 0.0]))
        ctl.step(q_W)
    u = changed.with_own_inertia(q_W, 1.5)
    np.testing.assert_array_equal(u, fresh.with_own_inertia(q_W, 1.5))
    assert not np.array_equal(u, AdmittanceController(p1, DT, "exact").with_own_inertia(q_W, 1.5))


def test_kept_exact_matrices_are_fresh_ones_and_not_shared():
    """update_matrices gives the same Phi, Gamma bit for bit whether its expm was kept from
    an earlier call or computed now (the kept one cleared), and a caller changing what it
    got changes nothing the next caller gets."""
    from app.control import admittance

    p = AdmittanceParams([3.0] * 3 + [0.5] * 3, [200.0] * 3 + [1.0] * 3, [9.0] * 3 + [0.2] * 3)
    first = update_matrices(p, DT, "exact")
    first[0][:] = 0.0  # a caller scribbling on its copy
    first[1][:] = 0.0
    kept = update_matrices(p, DT, "exact")
    admittance._EXPM_KEPT.clear()
    fresh = update_matrices(p, DT, "exact")
    for a, b in zip(kept, fresh, strict=True):
        np.testing.assert_array_equal(a, b)
    assert fresh[0].any() and fresh[1].any()
