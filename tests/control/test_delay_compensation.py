"""Delay compensation: the passivity controller on the one-axis bench, the force predictor
against closed forms and on the full astro_landing simulation."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from app.analysis.virtual_bounce import simulate_bounce
from app.control.delay_compensation import (
    V_FLOOR_M_S,
    ForcePredictor,
    PassivityController,
    tip_velocity_W,
)

M, K_WALL, V0 = 8.0, 3000.0, 0.1


@pytest.mark.parametrize("delay_steps", [5, 10, 20])
def test_compensation_restores_elastic_restitution(delay_steps: int) -> None:
    """With 5-20 ms delay the compensated rebound is within 2 % of elastic; off is > 15 % off."""
    off = simulate_bounce(M, K_WALL, v0_m_s=V0, delay_steps=delay_steps, duration_s=0.6)
    on = simulate_bounce(
        M, K_WALL, v0_m_s=V0, delay_steps=delay_steps, duration_s=0.6, compensation="passivity"
    )
    assert abs(off.restitution - 1.0) > 0.15
    assert abs(on.restitution - 1.0) < 0.02


def test_compensation_keeps_lossy_wall_restitution() -> None:
    """On a damped wall the compensated restitution with 10 ms delay is near the ideal one."""
    ideal = simulate_bounce(M, K_WALL, wall_C_Ns_m=20.0, v0_m_s=V0, duration_s=0.6)
    on = simulate_bounce(
        M,
        K_WALL,
        wall_C_Ns_m=20.0,
        v0_m_s=V0,
        delay_steps=10,
        duration_s=0.6,
        compensation="passivity",
    )
    assert on.restitution == pytest.approx(ideal.restitution, abs=0.03)


def test_passive_input_is_left_untouched() -> None:
    """When the model holds no surplus energy the wrench passes through unchanged."""
    pc = PassivityController(1e-3, [2.0] * 6)
    pc.reset(0.0)
    w = np.array([1.0, 0, 0, 0, 0, 0])
    for _ in range(10):
        out = pc.step(w, np.zeros(6), 0.0)
        assert out is w
    assert pc.beta_1_s == 0.0


def test_surplus_is_dissipated_without_reversing_velocity() -> None:
    """A surplus of energy produces a damping wrench opposite the velocity, capped per cycle."""
    dt = 1e-3
    pc = PassivityController(dt, [2.0] * 6, max_beta_dt=0.5)
    pc.reset(0.0)
    v = np.array([0.5, 0, 0, 0, 0, 0])
    out = pc.step(np.zeros(6), v, 0.25)  # model holds 0.25 J it was never given
    assert out[0] < 0.0
    assert pc.beta_1_s * dt == pytest.approx(0.5)
    assert -out[0] * dt / 2.0 <= 0.5 * v[0] + 1e-12  # velocity change <= half the velocity


def test_bad_cap_is_refused() -> None:
    """A damper cap outside (0, 1] is refused with the allowed range."""
    with pytest.raises(ValueError, match="max_beta_dt"):
        PassivityController(1e-3, [1.0] * 6, max_beta_dt=1.5)


# ------------------------------------------------------------------ force predictor


def _predictor_run(
    pred: ForcePredictor, force: Callable[[float], float], x_m: Callable[[float], float], n: int
) -> tuple[np.ndarray, list[float]]:
    """Feed the predictor a contact force seen ``delay_steps`` late on a still arm."""
    dt, d = pred.dt, pred.delay_steps
    out = np.zeros(6)
    truth = []
    for k in range(n):
        t = k * dt
        w = np.array([0.0, 0.0, force(t - d * dt), 0.0, 0.0, 0.0])
        out = pred.step(w, (0.0, 0.0, 0.0), (0.0, 0.0, x_m(t)), (0.0, 0.0, x_m(t)))
        truth.append(force(t))
    return out, truth


def test_predictor_recovers_the_undelayed_spring_force() -> None:
    """On a linear spring the predicted force is the force of now, not of D ago (up to the
    regression's velocity floor: k is read as k / (1 + (V_FLOOR / v)^2))."""
    k_wall, v = 3000.0, 0.1
    k_read = k_wall / (1.0 + (V_FLOOR_M_S / v) ** 2)
    pred = ForcePredictor(1e-3, 0.0, sensor_delay_steps=10)
    x = lambda t: -v * t  # noqa: E731  penetration grows linearly (x < 0: into the wall)
    out, truth = _predictor_run(pred, lambda t: k_wall * max(v * t, 0.0), x, 60)
    assert pred.k_N_m[2] == pytest.approx(k_read, rel=1e-9)
    seen = k_wall * v * (59 - 10) * 1e-3  # the sample that arrives now
    assert out[2] == pytest.approx(seen + k_read * v * 10e-3, rel=1e-9)
    assert out[2] == pytest.approx(truth[-1], rel=1e-3)


@pytest.mark.parametrize("compiled", [False, True])
def test_no_pull_predictor_never_predicts_a_pull(compiled: bool) -> None:
    """Leaving a spring, the delayed sample still pushes while the extrapolation has passed
    lift-off: the prediction crosses zero (a pull). With no_pull (a body lighter than the
    payload, where a pull is a large acceleration) it is 0 there, and unchanged before."""
    k_wall, v, d0 = 3000.0, 0.1, 4e-3  # leaving: penetration d0 - v t, gone after 40 ms
    x = lambda t: -d0 + v * t  # noqa: E731
    force = lambda t: k_wall * max(d0 - v * t, 0.0)  # noqa: E731
    n = 45  # 5 ms past lift-off; the sample of 10 cycles ago still pushes 1.5 N
    plain, _ = _predictor_run(ForcePredictor(1e-3, 0.0, 10, compiled=compiled), force, x, n)
    clipped, _ = _predictor_run(
        ForcePredictor(1e-3, 0.0, 10, compiled=compiled, no_pull=True), force, x, n
    )
    assert force((n - 1 - 10) * 1e-3) > 1.0 and plain[2] < -1.0  # a pull of > 1 N
    assert clipped[2] == 0.0
    early, _ = _predictor_run(ForcePredictor(1e-3, 0.0, 10, compiled=compiled), force, x, 30)
    early_np, _ = _predictor_run(
        ForcePredictor(1e-3, 0.0, 10, compiled=compiled, no_pull=True), force, x, 30
    )
    assert early_np[2] == early[2] > 0.0  # before lift-off: the same prediction


def test_predictor_removes_the_payload_inertia_of_the_sample_instant() -> None:
    """A payload accelerating in free flight: the sensor reads -m_p a of D cycles ago, the
    acceleration signal is h > D cycles old; paired at h, the output (the contact force) is
    zero to rounding, and a newer or older pairing would not be."""
    m_p, dt, d, h = 4.0, 1e-3, 5, 8
    pred = ForcePredictor(dt, m_p, sensor_delay_steps=d, accel_age_steps=h)
    assert pred.pairing_steps == h
    acc = lambda t: 0.5 * t + 20.0 * t * t  # noqa: E731  [m/s^2]
    for k in range(40):
        t = k * dt
        w = np.array([0.0, 0.0, -m_p * acc(t - d * dt), 0.0, 0.0, 0.0])
        out = pred.step(
            w, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0, 0, acc(t - h * dt))
        )
        if k > h:
            assert abs(out[2]) < 1e-12
    assert abs(m_p * (acc(39 * dt - d * dt) - acc(39 * dt - h * dt))) > 1e-3


def test_predictor_reads_the_stiffness_from_the_measured_force() -> None:
    """On a spring with the payload accelerating as eq. (1) moves B (a = F_c / M), the
    sensor reads F_c (M - m_p) / M; scaled by M / (M - m_p) its regression is the spring's
    stiffness (up to the velocity floor), as the regression of F_c itself would be."""
    k_wall, v, m_p, M, d = 3000.0, 0.1, 4.62, 14.62, 10
    k_read = k_wall / (1.0 + (V_FLOOR_M_S / v) ** 2)
    for body in (M, None):
        pred = ForcePredictor(1e-3, m_p, d, accel_age_steps=d, body_mass_kg=body)
        assert (pred.force_gain is None) == (body is None)
        for k in range(60):
            t = k * 1e-3
            f_c = k_wall * max(v * (t - d * 1e-3), 0.0)  # the contact force of D ago
            w = np.array([0.0, 0.0, f_c * (1.0 - m_p / M), 0.0, 0.0, 0.0])
            a_old = (0.0, 0.0, k_wall * max(v * (t - d * 1e-3), 0.0) / M)  # a of D ago
            x = (0.0, 0.0, -v * t)
            pred.step(w, (0.0, 0.0, -v), x, x, a_old)
        assert pred.k_N_m[2] == pytest.approx(k_read, rel=1e-9)
    assert ForcePredictor(1e-3, m_p, 1, body_mass_kg=1.5 * m_p).force_gain is None


def _crouch_correction_Ns(body_mass_kg: float | None) -> tuple[float, float]:
    """(impulse the predictor's stiffness term adds over a crouch in free flight [N s], its
    closed-form bound). B falls at 0.03 m/s; the sensor reads the limbs' reaction
    -m_p c'' of a cubic crouch (the CoM 7 mm along z in 0.4 s, 0.5-1 N: above the contact
    threshold) 1 cycle late; the acceleration is the encoder smoother's (h = 5) over B's
    position with +-2 um of seeded quantization error (m_p a about 0.4 N rms, as measured on
    the testbed). A twin with no contact (threshold inf) gives the output without the term.
    Bound: a force that is no function of position is read as the stiffness
    -g (dF/dt) / v at most, and the term moves it h cycles ahead, so the impulse is at most
    g h dt R, R = 12 m_p dc / T^2 the reaction's total rise (g = M / (M - m_p))."""
    from app.control.joint_estimator import JointAccelerationSmoother

    dt, d, h, m_p, M, v = 1e-3, 1, 5, 4.62, 14.62, -0.03
    dc, T = 0.007, 0.4
    reaction = lambda t: -m_p * dc * (6.0 - 12.0 * t / T) / T**2 if 0.0 <= t < T else 0.0  # noqa: E731
    preds = [
        ForcePredictor(dt, m_p, d, accel_age_steps=h, body_mass_kg=body_mass_kg, **kw)
        for kw in ({}, {"contact_threshold_N": float("inf")})
    ]
    smoother = JointAccelerationSmoother(dt, h, size=3)
    rng = np.random.default_rng(3)
    impulse = 0.0
    for k in range(700):
        t = k * dt - 0.1
        x = np.array([0.0, 0.0, v * t])
        a = smoother.update(x + rng.uniform(-2e-6, 2e-6, 3), t).copy()
        w = np.array([0.0, 0.0, reaction(t - d * dt), 0.0, 0.0, 0.0])
        out, bare = (p.step(w, (0.0, 0.0, v), x, x, a) for p in preds)
        impulse += (out[2] - bare[2]) * dt
    return impulse, M / (M - m_p) * h * dt * 12.0 * m_p * dc / T**2


def test_limb_reaction_in_free_flight_is_not_read_as_a_stiffness() -> None:
    """Limbs moving in free flight: the stiffness read from the measured force adds at most
    the closed-form bound (measured 0.4 of it); read from F_c, whose acceleration carries the
    encoders' noise, the clipped regression pushes against the motion far beyond it (the
    soft_landing plan's touchdown was +99 ms late so: 47 mN s over its crouch)."""
    impulse, bound = _crouch_correction_Ns(14.62)
    assert 0.0 <= impulse <= bound
    noisy, _ = _crouch_correction_Ns(None)
    assert noisy > 2.0 * bound


def test_predictor_ignores_noise_in_free_flight() -> None:
    """Below the contact threshold no stiffness is estimated: the wrench passes unchanged."""
    rng = np.random.default_rng(1)
    pred = ForcePredictor(1e-3, 0.0, sensor_delay_steps=20)
    for k in range(200):
        w = np.r_[0.0125 * rng.standard_normal(3), 0.0, 0.0, 0.0]
        x = -0.13 * k * 1e-3
        out = pred.step(w, (0.0, 0.0, -0.13), (0.0, 0.0, x), (0.0, 0.0, x - 0.0026))
        assert pred.k_N_m == (0.0, 0.0, 0.0)
        assert np.allclose(out, w)


def _unsensed_arm_impulse_Ns(noise_floor_N: float) -> float:
    """Impulse [N s] the predictor adds to the measured force over 0.5 s of free flight in
    which the arm changes pace (B from -0.10 to -0.13 m/s, in jerks: the smoother's
    acceleration 1 m/s^2 rms around the mean 0.06 m/s^2, as on the fake rig, whose engine
    runs behind real time in bursts) but the sensor sees only its noise (sigma 0.0125 N):
    a sensor that does not report the arm's accelerations (the fake Net F/T's)."""
    m_p, dt, d, h, n = 4.62, 1e-3, 10, 10, 500
    pred = ForcePredictor(
        dt, m_p, d, accel_age_steps=h, body_mass_kg=14.62, noise_floor_N=noise_floor_N
    )
    rng = np.random.default_rng(7)
    jerks = np.repeat(rng.standard_normal(n // 10), 10)  # 10-cycle bursts
    a_z = -0.03 / (n * dt) + (jerks - jerks.mean())  # integrates to -0.03 m/s exactly
    impulse = 0.0
    for k in range(n):
        w = np.r_[0.0125 * rng.standard_normal(3), 0.0, 0.0, 0.0]
        x = (0.0, 0.0, -0.1 * k * dt)
        out = pred.step(w, (0.0, 0.0, -0.1), x, x, (0.0, 0.0, a_z[k]))
        impulse += (out[2] - w[2]) * dt
    return impulse


def test_arm_accelerations_the_sensor_does_not_see_do_not_push_free_flight() -> None:
    """A measured force within the sensor's noise floor (6 sigma) holds no inertial force:
    the predictor passes it unchanged, so the arm's jerks add nothing (bound: 0); without
    the floor it adds m_p times the arm's change of velocity (4.62 kg * 0.03 m/s =
    0.139 N s: 9.5 mm/s on the 14.62 kg body, the fake rig's braked free flight)."""
    assert _unsensed_arm_impulse_Ns(6.0 * 0.0125) == 0.0
    assert _unsensed_arm_impulse_Ns(0.0) == pytest.approx(-4.62 * 0.03, rel=0.05)


def _weak_force_impulse_error_Ns(noise_window_s: float, seed: int) -> tuple[float, float]:
    """Impulse error [N s] of the predicted contact force over 2 s of a weak steady force
    (0.04 N, below the 0.075 N floor: a limb's reaction after a crouch) on a sensor that
    does see the arm's accelerations (the sample holds -m_p a, a 0.01 m/s^2 rms in 5-cycle
    jerks, the predictor given that exact acceleration of the sample's instant), and the
    error the sensor's noise alone gives (one sigma) [N s]."""
    m_p, dt, d, h, n, f0 = 4.62, 1e-3, 1, 5, 2000, 0.04
    pred = ForcePredictor(
        dt, m_p, d, accel_age_steps=h, body_mass_kg=14.62, noise_floor_N=0.075,
        noise_window_s=noise_window_s,
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    a_z = np.repeat(0.01 * rng.standard_normal(n // 5), 5)
    f_z = f0 - m_p * a_z + 0.0125 * rng.standard_normal(n)  # f_z[k]: the sample given at k
    error, m = 0.0, 0
    for k in range(n):
        x = (0.0, 0.0, -0.03 * k * dt)
        a = a_z[k - (h - d)] if k >= h - d else 0.0  # h old: the sample's own instant
        out = pred.step(np.r_[0.0, 0.0, f_z[k], 0.0, 0.0, 0.0], (0.0, 0.0, -0.03), x, x,
                        (0.0, 0.0, a))  # fmt: skip
        if k >= h + 10:  # paired from here
            error += (out[2] - f0) * dt
            m += 1
    return error, 0.0125 * np.sqrt(m) * dt


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_weak_force_keeps_its_inertial_force_removed_whatever_the_arm_does(seed: int) -> None:
    """Whether the sensor senses a force is decided on the sample or the mean of the last
    0.1 s: the 0.04 N is sensed throughout, every sample's -m_p a is removed, the predicted
    force is 0.04 N plus the sensor's noise (within 3 sigma of its impulse). A gate on the
    sample alone (a one-cycle window) opens on the samples whose arm acceleration pushes the
    force past the floor: it rectifies the acceleration into a steady push (measured
    -16 .. -26 mN s over these 2 s; the soft landing's touchdown moved with the crouch's
    start by -13 .. +37 ms)."""
    error, sigma = _weak_force_impulse_error_Ns(0.1, seed)
    assert abs(error) < 3.0 * sigma, (error, sigma)
    error_1, _ = _weak_force_impulse_error_Ns(1e-3, seed)
    assert error_1 < -20.0 * sigma  # -10 mN s and more


def test_the_mean_of_the_window_senses_a_force_below_the_floor_of_one_sample() -> None:
    """sensed(): a steady force f = 1.01 floor / sqrt(n) is sensed from the k-th sample on
    that makes k f > floor sqrt(k) (k > n / 1.01^2: 99 of the window's 100), 0.99 of it
    never; a sample above the floor is sensed at once."""
    dt, floor, n = 1e-3, 0.075, 100
    for scale, first in ((1.01, 99), (0.99, None)):
        pred = ForcePredictor(dt, 4.62, 1, noise_floor_N=floor, noise_window_s=n * dt)
        f = scale * floor / np.sqrt(n)
        seen = [pred.sensed((f, -f, 0.0)) for _ in range(3 * n)]
        k = [i + 1 for i, s in enumerate(seen) if s[0]]
        assert (k[0] if k else None) == first
        assert seen[-1] == (first is not None, first is not None, False)
        assert len(k) == (0 if first is None else 3 * n - first + 1)  # and on, steadily
    pred = ForcePredictor(dt, 4.62, 1, noise_floor_N=floor)
    assert pred.sensed((0.0, 0.0, 1.01 * floor)) == (False, False, True)


def test_predictor_bad_arguments_are_refused() -> None:
    """A negative delay or a one-sample window is refused with the allowed range."""
    with pytest.raises(ValueError, match="window >= 2"):
        ForcePredictor(1e-3, 1.0, 5, window=1)
    with pytest.raises(ValueError, match="sensor_delay_steps >= 0"):
        ForcePredictor(1e-3, 1.0, -1)
    with pytest.raises(ValueError, match="accel_age_steps >= 0"):
        ForcePredictor(1e-3, 1.0, 5, accel_age_steps=-1)
    with pytest.raises(ValueError, match="noise_window_s must be >= dt"):
        ForcePredictor(1e-3, 1.0, 5, noise_window_s=0.0)


def test_tip_velocity_matches_finite_differences_of_the_point() -> None:
    """The velocity of a flange-fixed point from joint rates is d/dt of its fk position."""
    from app.config import load
    from app.model.pa10 import PA10Kinematics

    kin = PA10Kinematics.from_config(load(None).arm)
    q = np.radians([10, 35, -5, 70, 8, 60, 3])
    qd = np.array([0.1, -0.2, 0.3, 0.05, -0.4, 0.2, 0.1])
    p = np.array([0.6, 0.1, 0.3])
    p_F = kin.fk(q).inverse().apply(p)  # the same point, fixed on the flange
    h = 1e-6
    v_fd = (kin.fk(q + h * qd).apply(p_F) - kin.fk(q - h * qd).apply(p_F)) / (2 * h)
    np.testing.assert_allclose(tip_velocity_W(kin.chain(q), p, qd), v_fd, atol=1e-8)


# ------------------------------------------------------------------ full simulation


def _restitution_error_pct(
    delay_s: float, mode: str, *extra: str, preset: str = "astro_landing"
) -> float:
    from app.config import load
    from app.experiments.runner import run_experiment

    cfg = load(
        preset,
        [f"sensor.delay_s={delay_s}", f'controller.delay_compensation.mode="{mode}"', *extra],
    )
    s = run_experiment(cfg).summary
    e, ref = s.emulation.restitution, s.reference.restitution
    assert e is not None and ref is not None
    return 100.0 * (e - ref) / ref


@pytest.mark.slow
def test_astro_landing_restitution_within_2_percent_at_10_ms() -> None:
    """With the predictor on, a 10 ms sensor delay leaves e within 2 % of the reference."""
    assert abs(_restitution_error_pct(0.01, "predictor")) <= 2.0


@pytest.mark.slow
def test_velocity_profile_restitution_within_2_percent_at_10_ms() -> None:
    """The stiff elastic pad too (the predictor's loop model serves both presets, nothing
    tuned per preset): at 10 ms sensor delay, realistic arm, e within 2 % of the reference
    (measured -0.83 %; the former pairing +3.65 %)."""
    assert abs(_restitution_error_pct(0.01, "predictor", preset="velocity_profile")) <= 2.0


@pytest.mark.slow
def test_astro_landing_predictor_harmless_without_delay() -> None:
    """With no sensor delay the predictor is at most 1 % (of e_ref) worse than off (both
    without the arm's feed-forward lead, so the predictor alone is compared)."""
    on = abs(_restitution_error_pct(0.0, "predictor", "arm.ik.velocity_lead_s=0"))
    off = abs(_restitution_error_pct(0.0, "off", "arm.ik.velocity_lead_s=0"))
    assert on <= off + 1.0


@pytest.mark.slow
@pytest.mark.parametrize("noise_factor", [1.0, 10.0])
def test_encoder_noise_does_not_brake_free_flight(noise_factor: float) -> None:
    """Realistic encoders (quantized angles, velocity noise sigma as configured and 10x it),
    10 ms sensor delay, the predictor on: the approach velocity is within 1 % of the
    commanded 0.13 m/s (on main the predictor braked it to 0.079 m/s at sigma = 1e-4)."""
    from app.config import load
    from app.experiments.runner import run_experiment

    base = load("astro_landing")
    sigma = base.arm.encoders.velocity_noise_rad_s * noise_factor
    cfg = load(
        "astro_landing",
        [
            "sensor.delay_s=0.01",
            "experiment.reference=false",
            f"arm.encoders.velocity_noise_rad_s={sigma}",
        ],
    )
    assert cfg.arm.encoders.enabled and cfg.controller.delay_compensation.mode == "predictor"
    approach = run_experiment(cfg).summary.emulation.approach_velocity
    assert approach is not None
    assert approach == pytest.approx(cfg.experiment.landing_velocity_m_s, rel=0.01)
