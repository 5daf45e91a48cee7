"""Simulated testbed rig: start pose, holding still, servo bandwidth, latency, F/T convention."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.config import G_EARTH, Config, with_values
from app.maths.rotations import rot_y
from app.model import astro, mjcf
from app.model.start_pose import default_start
from app.sim.testbed import SimRig
from app.types.rig import Rig

IDEAL_ARM = {"arm.encoders.enabled": False, "arm.servo.velocity_time_constant_s": 0.0}
"""The plant itself: exact joint readings, no drive lag (tests/sim/test_arm_interface.py
covers the interface)."""


@pytest.fixture(scope="module")
def rig() -> SimRig:
    cfg = with_values(Config(), {"controller.command_latency_s": 0.0, **IDEAL_ARM})
    return SimRig(cfg)


def _hanging_reference(rig: SimRig) -> tuple[np.ndarray, np.ndarray]:
    """Closed form of the ATI reading of the hanging payload: f_S = R^T m g, tau_S = c_S x f_S."""
    m, d = rig.model, rig.data
    mujoco.mj_forward(m, d)
    b, s = rig.ids.base_body, m.site("ft_site").id
    rot = d.site_xmat[s].reshape(3, 3)
    f_S = rot.T @ (m.body_subtreemass[b] * np.array([0.0, 0.0, -G_EARTH]))
    com_S = rot.T @ (d.subtree_com[b] - d.site_xpos[s])
    return f_S, np.cross(com_S, f_S)


def test_simrig_is_a_rig(rig):
    """SimRig satisfies the Rig protocol and says it is simulated."""
    assert isinstance(rig, Rig) and rig.simulated


@pytest.mark.parametrize("tilt", [0.0, 20.0])
def test_default_start_clearance(tilt):
    """At the default start the lowest foot is start_height_m above the table along its normal."""
    cfg = with_values(Config(), {"surface.tilt_deg": tilt})
    p = default_start(cfg)
    normal = rot_y(np.radians(tilt))[:, 2]
    top = np.array([*cfg.surface.center_m, cfg.surface.height_m])
    feet = astro.Astro(cfg.robot).rest_feet_B() + p
    gap = (feet - top) @ normal - cfg.robot.limbs.foot_radius_m
    assert gap.min() == pytest.approx(cfg.experiment.start_height_m, abs=1e-12)
    np.testing.assert_allclose(p[:2], cfg.surface.center_m)


def test_reset_places_b_at_the_requested_pose(rig):
    """reset() solves the arm IK so B is at the requested position and orientation."""
    target = default_start(rig.cfg) + np.array([0.03, -0.05, 0.02])
    quat = np.array([np.cos(0.1), 0.0, 0.0, np.sin(0.1)])  # 0.2 rad about z
    rig.reset(target, quat)
    truth = rig.truth().robot
    np.testing.assert_allclose(truth.p_B_W, target, atol=1e-9)
    assert abs(abs(truth.quat_W_B @ quat) - 1.0) < 1e-12
    np.testing.assert_allclose(truth.twist_B_W, 0.0, atol=1e-12)


def test_arm_holds_still_under_payload_weight(rig):
    """Hanging still, zero command: joints move < 1e-4 rad over 2 s and B stays put (< 0.1 mm)."""
    rig.reset(default_start(rig.cfg))
    q0 = rig.arm.read().q_rad
    p0 = rig.truth().robot.p_B_W
    for _ in range(2000):
        rig.advance(rig.dt)
    assert np.abs(rig.arm.read().q_rad - q0).max() < 1e-4
    assert np.linalg.norm(rig.truth().robot.p_B_W - p0) < 1e-4
    assert np.abs(rig.arm.read().qd_rad_s).max() < 1e-5


def test_sensor_reads_payload_weight_in_ati_convention(rig):
    """Hanging still, the true wrench is f_S = R_W_S^T m g and tau_S = com_S x f_S."""
    rig.reset(default_start(rig.cfg))
    rig.advance(0.1)
    f_S, tau_S = _hanging_reference(rig)
    mass = astro.payload_properties(rig.cfg.robot).mass_kg
    assert f_S[2] == pytest.approx(mass * G_EARTH, rel=1e-6)  # z_S points down at the start
    wrench = rig.true_wrench_S()
    np.testing.assert_allclose(wrench[:3], f_S, atol=1e-6)
    np.testing.assert_allclose(wrench[3:], tau_S, atol=1e-7)
    sample = rig.sensor.read()
    assert sample is not None and sample.status == 0
    assert np.all(np.abs(sample.wrench_S - wrench) < 6 * np.array(rig.cfg.sensor.noise_std) + 1e-2)


def test_sensor_torque_from_off_axis_com():
    """With B rolled 0.2 rad the com leaves z_S and the torque follows com_S x f_S."""
    cfg = Config()
    rig = SimRig(cfg)
    rig.reset(default_start(cfg), np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0]))
    rig.advance(0.05)
    f_S, tau_S = _hanging_reference(rig)
    assert np.linalg.norm(tau_S) > 0.1
    np.testing.assert_allclose(rig.true_wrench_S(), np.r_[f_S, tau_S], atol=2e-4)


def test_external_push_reaches_the_sensor(rig):
    """A static push (F, T) at B adds R^T F to the force and r_SB x R^T F + R^T T to the torque."""
    rig.reset(default_start(rig.cfg))
    push_W = np.array([2.0, -1.0, 5.0, 0.0, 0.0, 0.3])
    rig.apply_external_wrench_W(push_W)
    rig.advance(2.0)  # limbs and servo settle (lightly damped limbs)
    f_S, tau_S = _hanging_reference(rig)
    d, s = rig.data, rig.model.site("ft_site").id
    rot = d.site_xmat[s].reshape(3, 3)
    r_S = rot.T @ (d.xpos[rig.ids.base_body] - d.site_xpos[s])
    df_S = rot.T @ push_W[:3]
    expected = np.r_[f_S + df_S, tau_S + np.cross(r_S, df_S) + rot.T @ push_W[3:]]
    np.testing.assert_allclose(rig.true_wrench_S(), expected, atol=2e-4)
    rig.apply_external_wrench_W(np.zeros(6))


def test_feet_pressed_on_table_share_the_weight_with_the_sensor(rig):
    """B held 4 mm too low: feet push up and sensor force + foot forces = weight (statics)."""
    cfg = rig.cfg
    p = default_start(cfg) - np.array([0.0, 0.0, cfg.experiment.start_height_m + 0.004])
    rig.reset(p)
    rig.advance(0.3)
    truth = rig.truth().robot
    feet_W = truth.foot_force_W.sum(axis=0)
    assert feet_W[2] > 5.0 and np.all(truth.foot_force_W[:, 2] > 0)
    rot = rig.data.site_xmat[rig.model.site("ft_site").id].reshape(3, 3)
    f_sensor_W = rot @ rig.true_wrench_S()[:3]
    weight_W = astro.payload_properties(cfg.robot).mass_kg * np.array([0, 0, -G_EARTH])
    np.testing.assert_allclose(f_sensor_W - feet_W, weight_W, atol=0.05)


def test_servo_step_rise_time_matches_design(rig):
    """A joint velocity step reaches 90 % at the closed-form time of the designed loop (+-25 %)."""
    w = mjcf.servo_natural_frequency(rig.cfg)
    zeta = rig.cfg.arm.servo.damping_ratio
    t = np.linspace(0.0, 0.2, 200001)
    y = np.interp(t, *_step_response(w, zeta))
    t90_design = t[np.argmax(y >= 0.9)]
    for j in (0, 1, 3, 6):
        rig.reset(default_start(rig.cfg))
        u = np.zeros(7)
        u[j] = 0.1
        rig.set_servo(u)
        qd = []
        for _ in range(200):
            mujoco.mj_step(rig.model, rig.data)
            qd.append(rig.data.qvel[rig.arm_dofs[j]] / 0.1)
        t90 = (np.argmax(np.array(qd) >= 0.9) + 1) * rig.model.opt.timestep
        assert t90 == pytest.approx(t90_design, rel=0.25), j


def _step_response(w: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """Step response of (2 zeta w s + w^2) / (s^2 + 2 zeta w s + w^2), by fine Euler steps."""
    h, n = 1e-6, 200000
    x = np.zeros(2)  # (y_lowpass, dy)
    out = np.zeros(n)
    for k in range(n):  # y = lowpass + (2 zeta / w) d(lowpass)/dt
        ddx = w**2 * (1 - x[0]) - 2 * zeta * w * x[1]
        x = x + h * np.array([x[1], ddx])
        out[k] = x[0] + 2 * zeta / w * x[1]
    return np.arange(1, n + 1) * h, out


def test_servo_magnitude_at_bandwidth(rig):
    """A sine command at bandwidth_hz comes out at about 1/sqrt(2) of its amplitude."""
    f = rig.cfg.arm.servo.bandwidth_hz
    for j in (1, 5):
        rig.reset(default_start(rig.cfg))
        t = np.arange(400) * rig.dt
        qd = np.zeros(400)
        for k in range(400):
            u = np.zeros(7)
            u[j] = 0.05 * np.sin(2 * np.pi * f * t[k])
            rig.arm.command(u)
            rig.advance(rig.dt)
            qd[k] = rig.arm.read().qd_rad_s[j]
        tt = t[200:] + rig.dt
        basis = np.column_stack([np.sin(2 * np.pi * f * tt), np.cos(2 * np.pi * f * tt)])
        c = np.linalg.lstsq(basis, qd[200:], rcond=None)[0]
        assert np.hypot(*c) / 0.05 == pytest.approx(1 / np.sqrt(2), abs=0.1), j


def test_velocity_tracking_without_drift_under_load(rig):
    """A constant velocity on the loaded shoulder joint is tracked: position error < 2 mrad."""
    rig.reset(default_start(rig.cfg))
    q0 = rig.arm.read().q_rad
    u = np.array([0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig.arm.command(u)
    rig.advance(0.3)
    state = rig.arm.read()
    np.testing.assert_allclose(state.qd_rad_s, u, atol=2e-3)
    np.testing.assert_allclose(state.q_rad - q0, u * 0.3, atol=2e-3)


def test_command_latency_and_immediate_stop():
    """A command reaches the servo after latency_s / dt cycles; stop() zeroes it at once."""
    cfg = with_values(Config(), {"controller.command_latency_s": 0.003, **IDEAL_ARM})
    rig = SimRig(cfg)
    rig.start()
    u = np.full(7, 0.01)
    rig.arm.command(u)
    applied = []
    for _ in range(5):
        rig.advance(cfg.loop.dt)
        applied.append(rig.data.ctrl[rig._ctrl_v].copy())
    np.testing.assert_array_equal(np.array(applied)[:, 0], [0, 0, 0, 0.01, 0.01])
    rig.arm.stop()
    arm = np.r_[rig._ctrl_v, rig._ctrl_p]  # the limb servos hold their gravity feed-forward
    np.testing.assert_array_equal(rig.data.ctrl[arm], 0.0)
    rig.advance(cfg.loop.dt)
    np.testing.assert_array_equal(rig.data.ctrl[arm], 0.0)


def test_advance_returns_time_and_counts_samples(rig):
    """advance() moves sim time by dt and takes one sensor sample per control cycle."""
    rig.reset(default_start(rig.cfg))
    seq0 = rig.sensor.read().seq
    t = rig.advance(0.01)
    assert t == pytest.approx(0.01, abs=1e-12)
    assert rig.sensor.read().seq == seq0 + 10
    assert rig.arm.read().t_s == pytest.approx(t)


def test_divergence_is_an_error_not_a_silent_reset():
    """A diverging simulation (MuJoCo resets its state) stops the run with a clear error."""
    from app.errors import EmulatorError

    cfg = Config()
    rig = SimRig(cfg)
    rig.reset(default_start(cfg))
    rig.data.qvel[:] = 1e30  # blow it up
    with pytest.raises(EmulatorError, match="diverged"):
        rig.advance(cfg.loop.dt)
