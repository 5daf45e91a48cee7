"""Closed-form predictions (eq. 17-28) and the quasi-static criterion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.analysis.impacts import detect_contacts, summarize_impact
from app.analysis.predictions import (
    approach_velocity_bound_as_printed,
    contact_duration,
    contact_force_mean,
    foot_regime,
    held_force_ratio,
    held_normal_stiffness,
    limb_compliance,
    no_slip,
    normal_stiffness,
    predict_from_config,
    quasi_static_check,
    series,
)
from app.analysis.virtual_bounce import simulate_bounce
from app.config import load


def test_limb_compliance_matches_static_deflection() -> None:
    """C = J K^-1 J^T gives the same foot deflection as solving the joint springs directly."""
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 3)) * 0.1
    k = np.array([20.0, 12.0, 12.0])
    f = np.array([0.0, 0.0, 5.0])
    dphi = (J.T @ f) / k  # eq. (10), (14)
    np.testing.assert_allclose(limb_compliance(J, k) @ f, J @ dphi, rtol=1e-12)  # eq. (16)


def test_planar_two_link_normal_stiffness() -> None:
    """A straight-down single joint of length L under a sideways load has stiffness k / L^2."""
    L, k = 0.2, 10.0
    J = np.array([[L, 0.0], [0.0, 0.0], [0.0, L]])  # two joints, each moves the foot one way
    C = limb_compliance(J, np.array([k, 4 * k]))
    assert normal_stiffness(C, np.array([1.0, 0, 0])) == pytest.approx(k / L**2)
    assert normal_stiffness(C, np.array([0, 0, 1.0])) == pytest.approx(4 * k / L**2)
    assert series(100.0, math.inf) == pytest.approx(100.0)
    assert series(100.0, 100.0) == pytest.approx(50.0)


def test_rigid_probe_contact_duration_within_5_percent() -> None:
    """An ideal emulated rigid probe on an elastic pad touches for pi sqrt(m/K) within 5 %."""
    cfg = load("velocity_profile")
    pred = predict_from_config(cfg)
    r = simulate_bounce(pred.mass_kg, cfg.surface.stiffness_N_m, v0_m_s=0.1, duration_s=0.5)
    F = np.zeros((r.t_s.size, 1, 3))
    F[:, 0, 2] = r.force_true_N
    (ev,) = detect_contacts(r.t_s, F)
    assert ev.duration_s == pytest.approx(pred.contact_duration_s, rel=0.05)
    m = summarize_impact(r.t_s, F, np.column_stack([0 * r.v_m_s, 0 * r.v_m_s, r.v_m_s]))
    assert m is not None
    assert m.peak_force == pytest.approx(pred.contact_force_peak_N, rel=0.05)
    # eq. (21) is the mean force: impulse / duration
    assert m.impulse_Ns / m.contact_duration == pytest.approx(pred.contact_force_mean_N, rel=0.05)


def test_eq20_eq21_consistent_with_momentum() -> None:
    """F_mean * dt = 2 m v (eq. 18) for the eq. (20)-(21) closed forms."""
    m, K, v = 10.0, 8000.0, 0.13
    assert contact_force_mean(m, K, v) * contact_duration(m, K) == pytest.approx(2 * m * v)


def test_no_slip_is_mu_against_tan_theta_and_eq28_is_kept_as_printed() -> None:
    """mu >= tan(theta) holds up to atan(0.6) = 30.96 deg, at any approach speed; the
    printed eq. (28) (units s/kg) is kept, as printed, for comparison."""
    assert no_slip(0.6, 0.0) and no_slip(0.6, math.radians(30.9))
    assert not no_slip(0.6, math.radians(31.0))
    m, K, mu = 10.0, 8000.0, 0.6
    printed = approach_velocity_bound_as_printed(m, K, mu, math.radians(30))
    assert printed == pytest.approx(math.tan(math.radians(30)) * mu * contact_duration(m, K) / 20)
    assert approach_velocity_bound_as_printed(m, K, mu, 0.0) == 0.0  # "no landing on flat"


def test_held_foot_stiffness_is_the_pinned_static_solve() -> None:
    """A held foot pressed by delta along n takes f = J^-T K J^-1 delta (pin the foot, solve
    the joints): its normal stiffness is n^T C^-1 n, never below the sliding 1 / n^T C n,
    equal when n is a principal direction; the ratio is what friction must supply."""
    J = np.array([[0.10, 0.05, 0.0], [0.0, 0.13, 0.02], [0.03, 0.0, 0.08]])
    k = np.array([10.0, 6.0, 6.0])
    C = limb_compliance(J, k)
    n = np.array([0.0, 0.0, 1.0])
    f = np.linalg.solve(J.T, k * np.linalg.solve(J, n))  # force per metre of push
    assert held_normal_stiffness(C, n) == pytest.approx(f @ n, rel=1e-9)
    assert held_force_ratio(C, n) == pytest.approx(np.hypot(f[0], f[1]) / f[2], rel=1e-9)
    assert held_normal_stiffness(C, n) > normal_stiffness(C, n)
    w, V = np.linalg.eigh(C)
    assert held_normal_stiffness(C, V[:, 0]) == pytest.approx(normal_stiffness(C, V[:, 0]))
    assert foot_regime(0.6, 0.35) == "held" and foot_regime(0.6, 0.61) == "sliding"


def test_astro_feet_hold_on_the_landing_table() -> None:
    """ASTRO's feet need a tangential/normal ratio of 0.35 < mu = 0.6 to hold: eq. (17)
    with held feet (1764 N/m per limb, not the sliding 679 N/m) applies; a measured ratio
    above mu switches to sliding feet and a longer, softer contact."""
    cfg = load("astro_landing")
    held = predict_from_config(cfg)
    assert held.foot_regime == "held" and held.ratio_source == "model"
    assert held.tangential_normal_ratio == pytest.approx(0.352, abs=0.002)
    assert held.limb_stiffness_held_N_m == pytest.approx(1764, abs=1)
    assert held.limb_stiffness_sliding_N_m == pytest.approx(679, abs=1)
    sliding = predict_from_config(cfg, measured_ratio=0.8)
    assert sliding.foot_regime == "sliding" and sliding.ratio_source == "measured"
    assert sliding.contact_duration_s > 1.2 * held.contact_duration_s
    assert sliding.contact_force_peak_N < held.contact_force_peak_N


def test_astro_prediction_uses_all_six_limbs_on_flat_ground() -> None:
    """On the flat table all six feet touch together; K is their parallel sum."""
    pred = predict_from_config(load("astro_landing"))
    assert pred.n_contacts == 6
    assert pred.stiffness_N_m == pytest.approx(sum(pred.limb_normal_stiffness_N_m))
    assert pred.mass_kg > 6.0  # virtual m plus the real payload


def test_quasi_static_flags_a_lifting_limb() -> None:
    """A foot that leaves the surface while another still stands is a lift; a clean bounce is ok."""
    t = np.arange(0, 0.1, 1e-3)
    F = np.zeros((t.size, 2, 3))
    F[10:60, 0, 2] = 3.0
    F[10:40, 1, 2] = 3.0  # foot 1 lifts at t = 0.04 while foot 0 still touches
    q = quasi_static_check(t, F)
    assert not q.ok and q.lifts == ((pytest.approx(0.04), 1),)
    F[10:60, 1, 2] = 3.0
    assert quasi_static_check(t, F).ok
    F[20, 0, 2] = -1.0  # a pulling contact
    assert quasi_static_check(t, F).n_negative == 1
