"""The virtual-mass stability bound: closed forms, a time-domain simulation of the loop,
and the refusal of an unstable controller.m."""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np
import pytest

from app import config
from app.control.admittance import AdmittanceParams
from app.control.emulation import EmulationController
from app.control.mass_stability import LoopModel, mass_bound, ratio_bound, residual
from app.errors import ConfigError, ControllerError
from tests.control.servo_ode import servo_cycle

M_P = 4.62  # [kg] the payload of the loop simulations


def _cfg(*overrides: str) -> config.Config:
    return config.load("astro_landing", list(overrides))


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_ideal_arm_without_compensation_needs_the_payload_mass(n: int) -> None:
    """P = z^-N, no compensation: m z^N + m_p = 0 has |z| = (m_p/m)^(1/N), so the bound is
    m = m_p exactly, whatever the delay."""
    q = (np.array([1.0]), np.r_[1.0, np.zeros(n)])
    assert ratio_bound(q) == pytest.approx(1.0, rel=1e-6)


def test_ideal_arm_virtual_scheme_two_cycles() -> None:
    """P = z^-2, the virtual body's last acceleration added back: r z^2 - z + 1 = 0, whose
    complex roots have |z|^2 = 1/r: stable iff m > m_p."""
    q = (np.array([-1.0, 1.0]), np.array([1.0, 0.0, 0.0]))  # z^-2 - z^-1
    assert ratio_bound(q) == pytest.approx(1.0, rel=1e-6)


def test_measured_scheme_with_exact_velocities_cancels() -> None:
    """The measured acceleration at the sample's instant cancels the inertial feedback:
    no bound at all (the residual Q is zero)."""
    cfg = _cfg("controller.compensation.inertial=true", "controller.delay_compensation.mode=lead")
    model = dataclasses.replace(
        LoopModel.from_config(cfg, velocity_estimate_lag_s=0.0), velocity_from_angles=False
    )
    assert model.scheme == "measured"
    num, _ = residual(model)
    assert np.max(np.abs(num)) < 1e-12
    assert ratio_bound(residual(model)) == 0.0


def _simulate(model: LoopModel, m_kg: float, seconds: float) -> np.ndarray:
    """|virtual acceleration| per cycle of the free-flight loop, simulated in the time
    domain: the servo J q'' = kp (int u - q) + kv (u - q') (J = 1) integrated with RK4 in 20
    substeps per cycle, behind the command path's latency and first-order lag as
    ServoCommandPath steps them; the sensor through a FIFO; the measured velocity either the
    servo's own or (encoders) the filtered difference of position samples; the smoother's
    acceleration as the least-squares quadratic through the last 2h + 1 positions (paired
    with the sample held until it is as old, as the predictor does)
    (np.polyfit, independent of the z-domain algebra under test)."""
    dt, w, z = model.dt, model.servo_omega_n_rad_s, model.servo_zeta
    D, L, win = model.sensor_delay_cycles, model.command_latency_cycles, model.accel_window_cycles
    h = model.smoother_half_width
    ff_gain, ff_decay, ff_y = 1.0 / (2 * z * w), np.exp(-w / (2 * z) * dt), 0.0
    gain = 1.0 - np.exp(-dt / model.servo_lag_s) if model.servo_lag_s > 0 else 1.0
    alpha = (
        1.0 - np.exp(-dt / model.velocity_estimate_lag_s) if model.velocity_estimate_lag_s else 1.0
    )
    arm = np.zeros(3)  # x, v, integral of u
    x_v, v_v, a_prev, setpoint, v_rep = 0.0, 0.0, 0.0, 0.0, 0.0
    cmds = deque([0.0] * L)
    v_arm = deque([0.0] * (D + win + 2), maxlen=D + win + 2)
    x_arm = deque([0.0] * (2 * h + 1), maxlen=2 * h + 1)
    smoothed = deque([0.0] * (D + 1), maxlen=D + 1)
    held = max(h, D) if model.scheme == "smoothed" else D  # the predictor holds it to age h
    a_arm = deque([0.0] * (held + 1), maxlen=held + 1)
    lag = max(D - (win - 1) // 2, 0)
    t_fit = np.arange(2 * h + 1) * dt
    out = []
    for k in range(int(seconds / dt)):
        f_s = -M_P * a_arm[0]  # the sample is D cycles old (held to h: the predictor)
        smoothed.append(2.0 * np.polyfit(t_fit, np.array(x_arm), 2)[0])
        if model.scheme == "virtual":
            c = M_P * a_prev
        elif model.scheme == "measured":
            c = M_P * (v_arm[-1 - lag] - v_arm[-1 - lag - win]) / (win * dt)
        elif model.scheme == "smoothed":  # paired with the sample held to the smoother's age
            c = M_P * smoothed[-1]
        else:
            c = 0.0
        kick = 1.0 if k == 0 else 0.0  # an impulse of 1 N s / dt at the start
        a_v = (f_s + c + kick) / m_kg
        v_new = v_v + a_v * dt
        x_v += (v_v + v_new) * dt / 2
        v_v, a_prev = v_new, a_v
        ff = 0.0
        if model.servo_feedforward:  # s / (2 zeta w s + w^2) a_v, by its own recursion
            ff = (ff_y + a_v) * ff_gain
            ff_y = ff_decay * ff_y + (ff_decay - 1.0) * a_v
        cmds.append(v_v + model.lead_s * a_v + ff + model.k_track_1_s * (x_v - arm[0]))
        setpoint += gain * (cmds.popleft() - setpoint)
        v_before, x_before = arm[1], arm[0]
        arm = servo_cycle(arm, setpoint, w, z, dt)
        measured_v = arm[1]
        if model.velocity_from_angles:
            v_rep += alpha * ((arm[0] - x_before) / dt - v_rep)
            measured_v = v_rep
        v_arm.append(measured_v)
        x_arm.append(arm[0])
        a_arm.append((arm[1] - v_before) / dt)
        out.append(abs(a_v))
    return np.array(out)


def _grows(model: LoopModel, m_kg: float) -> bool:
    """The loop's response to a kick grows (late peak above the early one)."""
    a = _simulate(model, m_kg, 4.0)
    n = len(a)
    return bool(a[3 * n // 4 :].max() > a[n // 8 : n // 4].max())


@pytest.mark.parametrize(
    "scheme, window, ff, delay_s",
    [
        ("none", 1, False, 0.001),
        ("virtual", 1, False, 0.001),
        ("measured", 5, False, 0.001),
        ("none", 1, True, 0.001),
        ("smoothed", 1, False, 0.001),
        ("smoothed", 1, False, 0.01),
        ("smoothed", 1, True, 0.001),
    ],
    ids=str,
)
def test_bound_matches_time_domain_simulation(
    scheme: str, window: int, ff: bool, delay_s: float
) -> None:
    """The loop simulated cycle by cycle settles 10 % above the bound and grows 10 % below
    it, for each compensation scheme, with and without the servo inverse, with astro_landing's
    realistic arm (latency, the drive's 3 ms lag, encoder velocities from filtered angle
    differences, the smoother's window of h = max(D, 5))."""
    base = LoopModel.from_config(_cfg(f"sensor.delay_s={delay_s}"))
    assert base.servo_lag_s > 0 and base.velocity_from_angles and base.velocity_estimate_lag_s > 0
    model = dataclasses.replace(
        base, scheme=scheme, accel_window_cycles=window, servo_feedforward=ff
    )
    m_min = ratio_bound(residual(model)) * M_P
    assert m_min > 0.5
    assert not _grows(model, 1.1 * m_min)
    assert _grows(model, 0.9 * m_min)


def test_former_scheme_bound_explains_the_divergence() -> None:
    """The former compensation (the virtual body's own acceleration) is bounded between the
    masses that held (6 kg) and diverged (4 kg) on the full testbed (then: exact joint
    velocities, no drive lag, no delay compensation)."""
    cfg = _cfg("controller.delay_compensation.mode='off'")
    base = LoopModel.from_config(cfg, velocity_estimate_lag_s=0.0)
    model = dataclasses.replace(base, scheme="virtual", servo_lag_s=0.0, velocity_from_angles=False)
    assert 4.0 < ratio_bound(residual(model)) * M_P < 6.0


def test_unstable_mass_is_refused_naming_the_bound() -> None:
    """Without inertial compensation a 0.7 kg virtual mass is below the bound (1.15 kg with
    the realistic arm and the predictor's 4 ms arm lead): the controller refuses it at
    construction, naming controller.m[0] and the bound in kg."""
    cfg = _cfg("controller.m=[0.7,0.7,0.7,0.5,0.5,0.5]")
    bound = mass_bound(cfg, EmulationController.payload_model(cfg).mass_kg)
    assert 0.7 < bound.mass_kg < 4.62
    with pytest.raises(ConfigError, match=r"controller\.m\[0\] = 0\.7 kg is unstable") as exc:
        EmulationController(cfg)
    assert f"m > {bound.mass_kg:.3g} kg" in str(exc.value)


def test_live_mass_below_the_bound_is_refused() -> None:
    """A live parameter change below the bound (the console's slider) raises
    ControllerError with the bound; the one in force is kept."""
    cfg = _cfg()
    ctl = EmulationController(cfg)
    p = ctl.params
    low = AdmittanceParams(m=np.array([10.0, 10.0, 0.8, 0.5, 0.5, 0.5]), K=p.K, C=p.C)
    with pytest.raises(ControllerError, match=r"controller\.m\[2\] = 0\.8 kg is unstable"):
        ctl.set_params(low)
    np.testing.assert_array_equal(ctl.params.m, p.m)


def test_cli_refuses_with_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """`mgemu run` with an unstable m exits 2 with the reason, before running."""
    from app.cli import main

    m = "controller.m=[0.7,0.7,0.7,0.5,0.5,0.5]"
    rc = main(["run", "astro_landing", "--no-log", "--set", m])
    assert rc == 2
    assert "controller.m[0] = 0.7 kg is unstable: the loop needs m >" in capsys.readouterr().err


def test_contact_bound_with_the_predictor_and_inertial_compensation() -> None:
    """With the predictor and inertial compensation a mass below 2 x the payload's, stable
    in free flight, is refused by the contact bound (its own reason, naming the bound in kg,
    live too); the sweep's 2 x (a rounding below 2 m_p) is accepted; lead mode and the
    uncompensated predictor have no contact bound."""
    from app.experiments.sweep import apply_value

    cfg = _cfg("controller.compensation.inertial=true")
    m_p = EmulationController.payload_model(cfg).mass_kg
    bound = mass_bound(cfg, m_p)
    assert bound.contact_mass_kg == pytest.approx(2.0 * m_p)
    assert bound.mass_kg < 0.2 * m_p  # free flight alone would take 4.62 kg
    why = bound.reason(m_p, 2)
    assert why is not None and why.startswith("controller.m[2] = 4.62 kg is too light")
    assert "m >= 9.24 kg (2 x the payload's 4.62 kg)" in why
    assert bound.reason(float(apply_value(cfg, "mass_ratio", 2.0).controller.m[2]), 2) is None
    with pytest.raises(ConfigError, match=r"controller\.m\[0\] = 4\.62 kg is too light"):
        EmulationController(apply_value(cfg, "mass_ratio", 1.0))
    ctl = EmulationController(apply_value(cfg, "mass_ratio", 2.5))
    p = ctl.params
    low = AdmittanceParams(m=np.array([8.0, 12.0, 12.0, 0.5, 0.5, 0.5]), K=p.K, C=p.C)
    with pytest.raises(ControllerError, match=r"controller\.m\[0\] = 8 kg is too light"):
        ctl.set_params(low)
    for other in (
        "controller.delay_compensation.mode=lead",
        "controller.compensation.inertial=false",
    ):
        c = config.load("astro_landing", [other])
        assert mass_bound(c, m_p).contact_mass_kg == 0.0


@pytest.mark.slow
def test_twice_the_robot_mass_lands_within_5_percent_with_the_realistic_arm() -> None:
    """m = 2 x the robot's mass, the contact bound, with inertial compensation, the preset's
    predictor and the realistic arm interface (encoders, 25 Hz servo, drive lag): valid and
    within 5 % of the reference (measured -2.0 %; before the payload's moment came from B's
    own acceleration, -74 % and invalid: the body touched down tilted and left spinning)."""
    from app.experiments.runner import run_experiment
    from app.experiments.sweep import apply_value

    cfg = apply_value(_cfg("controller.compensation.inertial=true"), "mass_ratio", 2.0)
    s = run_experiment(cfg).summary
    assert s.valid, s.invalid
    e, ref = s.emulation.restitution, s.reference.restitution
    assert e is not None and ref is not None
    assert abs(e - ref) / ref <= 0.05


@pytest.mark.slow
def test_half_the_robot_mass_lands_within_5_percent_with_an_ideal_arm() -> None:
    """m = 0.5 x the robot's mass (inertial compensation from the measured acceleration, the
    servo inverse, the automatic lead): astro_landing's restitution is within 5 % of the
    reference world's body of mass m, with an ideal arm interface (exact joint velocities,
    no drive velocity lag). With the realistic arm model (encoders on, 3 ms drive lag) the
    bound refuses the servo inverse, and without it the 25 Hz servo cannot follow."""
    from app.experiments.runner import run_experiment
    from app.model.astro import payload_properties

    m = 0.5 * payload_properties(_cfg().robot).mass_kg
    cfg = _cfg(
        f"controller.m=[{m},{m},{m},0.5,0.5,0.5]",
        "controller.compensation.inertial=true",
        "controller.delay_compensation.mode=lead",
        "arm.ik.servo_feedforward=true",
        "arm.encoders.enabled=false",
        "arm.servo.velocity_time_constant_s=0",
    )
    s = run_experiment(cfg).summary
    assert s.emulated_mass_kg == pytest.approx(m)
    e, ref = s.emulation.restitution, s.reference.restitution
    assert e is not None and ref is not None
    assert abs(e - ref) / ref <= 0.05


def test_an_accelerometer_sampled_with_the_wrench_leaves_no_bound() -> None:
    """With sensor.accelerometer and inertial compensation the sample carries the inertial
    force it removes (Q = 0): no free-flight and no contact bound, so half the robot's mass
    is accepted; without inertial compensation the predictor's bound is as before."""
    from app.experiments.sweep import apply_value

    cfg = _cfg("controller.compensation.inertial=true", "sensor.accelerometer.enabled=true")
    m_p = EmulationController.payload_model(cfg).mass_kg
    bound = mass_bound(cfg, m_p)
    assert bound.model.scheme == "accelerometer"
    assert bound.ratio == 0.0 and bound.contact_ratio == 0.0
    num, _ = residual(bound.model)
    assert not np.any(num)
    assert bound.reason(0.5 * m_p, 2) is None
    EmulationController(apply_value(cfg, "mass_ratio", 0.5))  # not refused
    plain = _cfg("sensor.accelerometer.enabled=true")
    assert mass_bound(plain, m_p).ratio == mass_bound(_cfg(), m_p).ratio > 0.0


@pytest.mark.slow
def test_half_the_robot_mass_with_an_accelerometer_and_the_realistic_arm() -> None:
    """m = 0.5 x the robot's mass on the realistic arm (encoders, 25 Hz servo, drive lag)
    with the accelerometer, inertial compensation, the predictor and the servo inverse: the
    run does not fault and its restitution is within 10 % of the reference's body of mass m
    (measured +6.1 %: part 7's 5 % is not met; seeds 1-3 give +5.3 to +11.0 %). Without
    the accelerometer this mass is refused (the contact bound, above)."""
    from app.experiments.runner import run_experiment
    from app.experiments.sweep import apply_value

    base = _cfg(
        "controller.compensation.inertial=true",
        "sensor.accelerometer.enabled=true",
        "arm.ik.servo_feedforward=true",
    )
    s = run_experiment(apply_value(base, "mass_ratio", 0.5)).summary
    assert not s.safety.faulted, s.safety
    e, ref = s.emulation.restitution, s.reference.restitution
    assert e is not None and ref is not None
    assert abs(e - ref) / ref <= 0.10
