"""A limb crouch in free flight moves the emulated base as momentum conservation says: the
testbed's admittance, driven by the F/T sensor's reading of the limbs' reaction, shifts B by
the closed form and leaves it at rest, like the free-floating reference world
(app.sim.testbed: the sensor's cycle mean; app.control.virtual_body)."""

from __future__ import annotations

import numpy as np
import pytest

from app import config
from app.control.delay_compensation import predictor_lead_s
from app.control.joint_estimator import smoother_half_width
from app.experiments.plans import plan_from_data
from app.experiments.preview import plan_config, predict_emulation, predict_reference
from app.model.astro import payload_properties, posture_com_shift_B
from app.model.emulated import emulated_body

CFG = config.load()
CROUCH = {
    "name": "crouch_in_flight",
    "asteroid": "zero",
    "horizon_s": 1.0,
    "approach": {"clearance_m": 0.1},
    "steps": [{"posture": "crouch", "duration_s": 0.4, "interpolation": "cubic"}],
}


@pytest.fixture(scope="module")
def runs():
    plan = plan_from_data(CROUCH, CFG)
    cfg = plan_config(plan, CFG)
    return cfg, predict_reference(plan, cfg), predict_emulation(plan, cfg)


def _closed_form_shift_m(cfg, q_start: np.ndarray, q_end: np.ndarray) -> float:
    r"""Vertical shift of B [m]: the whole emulated body's CoM stays put (no force, at rest),
    so :math:`\Delta p_B = -(m_p / M)\,\Delta c_p` with the payload's CoM shift in B
    :math:`\Delta c_p` (= m_limbs / m_p times the limbs' own) and B level."""
    m_p = payload_properties(cfg.robot).mass_kg
    big_m = emulated_body(cfg).mass_kg
    dc = posture_com_shift_B(cfg.robot, q_end) - posture_com_shift_B(cfg.robot, q_start)
    return float(-(m_p / big_m) * dc[2])


def test_crouch_in_free_flight_shifts_the_emulated_base_by_the_closed_form(runs):
    """With no force on it, the emulated base ends the crouch at rest (< 0.3 mm/s) and
    shifted by -(m_p/M) times the payload's CoM shift (its own limb angles, sag and all) to
    0.1 mm of a 2.2 mm shift; the reference world's base does the same. (Sampling the
    sensor once per cycle read the servos' per-cycle torque steps at one phase: B ended
    0.3 mm up instead of 2.2 mm down, still moving at 3.2 mm/s.)"""
    cfg, ref, emu = runs
    for run in (ref, emu):
        shift = _closed_form_shift_m(cfg, run.q_limbs_rad[0], run.q_limbs_rad[-1])
        assert shift < -2e-3  # the crouch lifts the limbs' CoM: B goes down
        dz = run.p_B_W[-1, 2] - run.p_B_W[0, 2]
        assert dz == pytest.approx(shift, abs=1e-4), run.world
        assert np.abs(run.v_B_W[-50:, 2]).max() < 3e-4, run.world


def test_emulated_base_follows_the_reference_through_the_crouch(runs):
    """Sample by sample over the crouch and after it, B's height on the testbed stays within
    0.1 mm of the free-floating reference world's (both start at rest; 2.6 mm apart before
    the sensor read the cycle's mean)."""
    _, ref, emu = runs
    n = min(len(ref.t_s), len(emu.t_s))
    np.testing.assert_allclose(emu.t_s[:n], ref.t_s[:n])
    dz_ref = ref.p_B_W[:n, 2] - ref.p_B_W[0, 2]
    dz_emu = emu.p_B_W[:n, 2] - emu.p_B_W[0, 2]
    assert np.abs(dz_emu - dz_ref).max() < 1e-4


@pytest.mark.slow
def test_falling_crouch_with_the_predictor_leaves_the_emulated_com_velocity():
    """Falling at 3 cm/s in zero gravity, no contact, the force predictor on: the crouch
    must leave the emulated body's CoM velocity where it was. The predictor cannot tell the
    limbs' reaction on the sensor from a contact; it may move it over its lead
    (h + t_a = 6.25 ms) as if it were one, at most g (h + t_a) R / M with R = 12 m_p dc / T^2
    the reaction's rise over the cubic (g = M / (M - m_p), dc the model's CoM shift):
    1.55 mm/s. Measured: 0.40 mm/s; 3.49 mm/s while the stiffness was regressed on the
    contact-force estimate, whose smoothed acceleration carries the encoders' noise
    (soft_landing's touchdown +99 ms late)."""
    plan = plan_from_data(
        {**CROUCH, "horizon_s": 0.8, "delay_compensation": "predictor",
         "approach": {"velocity_m_s": [0.0, 0.0, -0.03], "clearance_m": 0.2}},
        CFG,
    )  # fmt: skip
    cfg = plan_config(plan, CFG)
    run = predict_emulation(plan, cfg)
    assert run.fault is None and not run.in_contact.any()
    m_p, big_m = payload_properties(cfg.robot).mass_kg, emulated_body(cfg).mass_kg
    dc = posture_com_shift_B(cfg.robot, np.array(plan.steps[0].targets_rad))[2]
    h = smoother_half_width(round(cfg.sensor.delay_s / cfg.loop.dt))
    lead_s = h * cfg.loop.dt + predictor_lead_s(cfg)  # the pairing's age + the lead ahead
    rise_N = 12.0 * m_p * abs(dc) / plan.steps[0].duration_s ** 2
    bound = big_m / (big_m - m_p) * lead_s * rise_N / big_m
    dv = run.vcom_W[-1] - run.vcom_W[0]
    assert abs(dv[2]) <= bound, (dv, bound)
    assert np.hypot(dv[0], dv[1]) <= bound
