"""The controller's virtual-body stage alone: hold, prescribed twist, eq. (1) and its input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app import config
from app.control.admittance import AdmittanceController, AdmittanceParams
from app.control.emulation import EmulationController
from app.control.virtual_body import AdmittanceInput, ArmMeasurement, VirtualBody, VirtualStep
from app.control.wrench import inertial_wrench_W
from app.maths.rotations import quat_exp, quat_mul
from app.maths.se3 import SE3
from app.model.emulated import emulated_body
from app.model.mount import mount_from_config
from app.model.pa10 import PA10Kinematics

DT = 1e-3
G_CUSTOM = 0.5  # [m/s^2], large enough to see in a few steps


def _cfg(*overrides: str) -> config.Config:
    return config.load(
        "astro_landing",
        [
            "controller.gravity.preset=custom",
            f"controller.gravity.custom_m_s2={G_CUSTOM}",
            "controller.C=[1.0,1.0,1.0,0.1,0.1,0.1]",
            *overrides,
        ],
    )


def _body(cfg: config.Config) -> VirtualBody:
    payload = EmulationController.payload_model(cfg)
    params = AdmittanceParams(m=cfg.controller.m, K=cfg.controller.K, C=cfg.controller.C)
    adm = AdmittanceController(params, cfg.loop.dt, cfg.controller.discretization)
    return VirtualBody(adm, AdmittanceInput(cfg, payload, params.m), cfg.controller.ramp_time_s)


def _arm(cfg: config.Config) -> ArmMeasurement:
    kin = PA10Kinematics.from_config(cfg.arm)
    frames = kin.chain(np.deg2rad(cfg.arm.home_deg))
    return ArmMeasurement(frames, mount_from_config(cfg).poses(frames.T_W_F), np.zeros(7))


T_START = SE3.from_quat([0.0, 1.0, 0.0, 0.0], [0.6, 0.0, 0.5])


def test_hold_stays_put_whatever_the_wrench() -> None:
    """Holding, the body keeps the given pose at rest, even with a large wrench."""
    cfg = _cfg()
    vb = _body(cfg)
    vb.hold(T_START)
    for _ in range(5):
        s = vb.step(np.full(6, 50.0), _arm(cfg))
    np.testing.assert_array_equal(s.p_W, T_START.p)
    np.testing.assert_array_equal(s.quat_W, T_START.quat())
    assert not s.twist_W.any() and not s.dx.any() and not s.accel_W.any()
    assert s.passivity is None


def test_prescribed_twist_integrates_pose() -> None:
    """A prescribed twist moves the body by v n dt and turns it by exp(w n dt), left-applied."""
    cfg = _cfg()
    vb = _body(cfg)
    vb.hold(T_START)
    twist = np.array([0.01, -0.02, 0.13, 0.3, -0.1, 0.2])
    vb.prescribe(twist)
    n = 200
    for _ in range(n):
        s = vb.step(np.zeros(6), _arm(cfg))
    np.testing.assert_allclose(s.p_W, T_START.p + n * DT * twist[:3], atol=1e-12)
    expected = Rotation.from_rotvec(n * DT * twist[3:]) * Rotation.from_matrix(T_START.R)
    got = Rotation.from_quat(s.quat_W, scalar_first=True)
    assert (got * expected.inv()).magnitude() < 1e-12
    np.testing.assert_array_equal(s.twist_W, twist)


def test_emulation_follows_eq1_closed_form() -> None:
    """Under a constant contact force, v_z(t) = v0 e^{-Ct/M} + (q/C)(1 - e^{-Ct/M}) with
    q = F - m_e g: the emulated weight enters eq. (1); M = m + m_p, the predictor's preset
    (eq. 1 supplies the payload's inertia itself; the still arm's sensor reads none)."""
    cfg = _cfg()
    vb = _body(cfg)
    vb.hold(T_START)
    v0 = np.array([0.0, 0.0, -0.13, 0.0, 0.0, 0.0])
    vb.prescribe(v0)
    vb.emulate()
    F = 3.0
    wrench = np.array([0.0, 0.0, F, 0.0, 0.0, 0.0])
    n = 300
    for _ in range(n):
        s = vb.step(wrench, _arm(cfg))
    assert cfg.controller.delay_compensation.mode == "predictor"
    m, C = emulated_body(cfg).mass_kg, cfg.controller.C[2]
    q = F - m * G_CUSTOM
    decay = np.exp(-C * n * DT / m)
    assert s.twist_W[2] == pytest.approx(v0[2] * decay + q / C * (1.0 - decay), rel=1e-9)
    assert s.passivity is not None and s.passivity.model_energy_J > 0.0
    a_z = (q - C * s.twist_W[2]) / m  # eq. (1) at the end of the step
    assert s.accel_W[2] == pytest.approx(a_z, rel=1e-3)


def test_non_finite_wrench_holds_the_emulated_body() -> None:
    """A NaN wrench takes no step of eq. (1): pose and twist stay, no observer reading."""
    cfg = _cfg()
    vb = _body(cfg)
    vb.hold(T_START)
    vb.prescribe(np.array([0.0, 0.0, -0.1, 0.0, 0.0, 0.0]))
    vb.emulate()
    before = vb.step(np.zeros(6), _arm(cfg))
    after = vb.step(np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]), _arm(cfg))
    np.testing.assert_array_equal(after.p_W, before.p_W)
    np.testing.assert_array_equal(after.twist_W, before.twist_W)
    assert after.passivity is None and not after.accel_W.any()


def test_input_wrench_adds_external_and_emulated_weight() -> None:
    """q = w_B + w_ext - m_e g z (delay compensation off, no inertial term)."""
    cfg = _cfg()
    vb = _body(cfg)
    vb.hold(T_START)
    inputs = vb.inputs
    inputs.external_W = np.array([1.0, 0.0, 2.0, 0.0, 0.1, 0.0])
    w_B = np.array([0.5, -0.5, 4.0, 0.01, 0.0, -0.02])
    q, reading = inputs.wrench(w_B, vb.state, 0.0, _arm(cfg))
    expected = w_B + inputs.external_W
    expected[2] -= emulated_body(cfg).mass_kg * G_CUSTOM
    np.testing.assert_allclose(q, expected, atol=1e-15)
    assert reading.beta_1_s == 0.0


def test_input_wrench_inertial_term_is_the_measured_arm_acceleration() -> None:
    """With inertial compensation q gains m_payload times the arm's measured acceleration
    (J qd differenced), not the virtual body's own acceleration (delay compensation off:
    with the predictor the force it returns is already free of the payload's inertia)."""
    cfg = _cfg(
        "controller.compensation.inertial=true",
        "sensor.delay_s=0",
        "controller.delay_compensation.mode='off'",
    )
    vb = _body(cfg)
    vb.hold(T_START)
    arm0 = _arm(cfg)
    still = vb.state
    a_virtual = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    moving = VirtualStep(still.p_W, still.quat_W, still.twist_W, still.dx, a_virtual, None)
    q0, _ = vb.inputs.wrench(np.zeros(6), moving, 0.0, arm0)
    qd = np.array([0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0])  # joint 4 speeds up in one cycle
    arm1 = ArmMeasurement(arm0.frames, arm0.poses, qd)
    q1, _ = vb.inputs.wrench(np.zeros(6), moving, 0.0, arm1)
    p_B = arm0.poses.T_W_B.p
    a_tip = PA10Kinematics.jacobian_from_chain(arm0.frames, p_B) @ qd / DT
    payload = EmulationController.payload_model(cfg)
    com_rel = arm0.poses.T_W_S.apply(payload.com_S) - p_B
    expected = inertial_wrench_W(payload.mass_kg, com_rel, a_tip[:3], a_tip[3:])
    np.testing.assert_allclose(q1 - q0, expected, atol=1e-9)
    assert abs(expected[2] - payload.mass_kg * a_virtual[2]) > 1.0


def test_with_the_predictor_the_inertial_moment_is_of_bs_own_acceleration() -> None:
    """Predictor + inertial compensation: the payload's moment about B added back is
    r x m_p (a_B + alpha x r) with a_B the smoother's acceleration of B's measured position
    (the one the predictor removed the force with), not J qdd, which misses J' qd (a false
    steady acceleration whose moment tilted the emulated robot in free flight)."""
    cfg = _cfg("controller.compensation.inertial=true")
    vb = _body(cfg)
    vb.hold(T_START)
    assert vb.inputs.predictor is not None and vb.inputs.inertial is not None
    arm0 = _arm(cfg)
    qdd = np.array([0.0, 0.2, 0.0, -0.3, 0.0, 0.1, 0.0])
    J = PA10Kinematics.jacobian_from_chain(arm0.frames, arm0.poses.T_W_B.p)
    a_tip = J[:3] @ qdd + np.array([0.4, -0.2, 0.1])  # J' qd != 0
    arm = ArmMeasurement(arm0.frames, arm0.poses, np.zeros(7), qdd, a_tip)
    w_B = np.array([0.0, 0.0, 0.0, 0.01, -0.02, 0.005])  # no force: nothing to predict
    q, _ = vb.inputs.wrench(w_B, vb.state, 0.0, arm)
    payload = EmulationController.payload_model(cfg)
    com_rel = arm0.poses.T_W_S.apply(payload.com_S) - arm0.poses.T_W_B.p
    alpha = J[3:] @ qdd
    a_com = a_tip + np.cross(alpha, com_rel)
    expected = w_B[3:] + np.cross(com_rel, payload.mass_kg * a_com)
    np.testing.assert_allclose(q[3:], expected, atol=1e-12)
    wrong = w_B[3:] + np.cross(com_rel, payload.mass_kg * (J[:3] @ qdd + np.cross(alpha, com_rel)))
    assert np.max(np.abs(wrong - expected)) > 1e-2  # the test tells the two apart


def test_passivity_mode_damps_an_energy_surplus() -> None:
    """Energy the port did not supply (here the emulated weight's work while falling) shows
    as a damper rate beta > 0; only in mode passivity does it act (a slower fall)."""
    falls = {}
    for mode in ("off", "passivity"):
        cfg = _cfg(f"controller.delay_compensation.mode='{mode}'")
        vb = _body(cfg)
        vb.hold(T_START)
        vb.prescribe(np.array([0.0, 0.0, -0.1, 0.0, 0.0, 0.0]))
        vb.emulate()
        for _ in range(50):
            s = vb.step(np.zeros(6), _arm(cfg))
        assert s.passivity is not None and s.passivity.beta_1_s > 0.0  # observed in both
        falls[mode] = -s.twist_W[2]
    assert falls["passivity"] < falls["off"]


def test_ramped_parameters_report_the_target() -> None:
    """params gives the ramp's target at once while the admittance moves toward it."""
    cfg = _cfg()
    vb = _body(cfg)
    target = AdmittanceParams(m=cfg.controller.m, K=[0, 0, 50.0, 0, 0, 0], C=cfg.controller.C)
    vb.set_params(target)
    assert vb.params == target and vb.admittance.params != target


def test_prescribed_rotation_uses_the_shared_quaternion_maths() -> None:
    """One prescribed step turns the body by quat_exp(w dt) * q exactly."""
    cfg = _cfg()
    vb = _body(cfg)
    vb.hold(T_START)
    w = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    vb.prescribe(w)
    s = vb.step(np.zeros(6), _arm(cfg))
    np.testing.assert_array_equal(s.quat_W, quat_mul(quat_exp(w[3:] * DT), T_START.quat()))
