"""Impact metrics beyond the normal axis against closed forms on synthetic impacts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.analysis.beyond_normal import (
    beyond_normal,
    body_inertia_com_B,
    compression_peak,
    spin_error_pct,
)
from app.analysis.impacts import detect_contacts

DT = 1e-3


def _impact(spike_N: float = 0.0, spin_out: float = 0.0, slip_foot: bool = False):
    """A 12 kg body lands at 0.1 m/s on two feet: a 0.14 s half-sine of 30 N peak on z,
    then leaves at 0.08 m/s spinning about y; a first-touch spike on foot 0."""
    t = np.arange(0.0, 1.0, DT)
    F = np.zeros((t.size, 2, 3))
    on = (t >= 0.2) & (t < 0.34)
    half = 15.0 * np.sin(math.pi * (t[on] - 0.2) / 0.14)
    F[on, 0, 2] = F[on, 1, 2] = half
    F[on, 1, 0] = (0.6 if slip_foot else 0.2) * half  # foot 1's tangential / normal
    F[(t >= 0.2) & (t < 0.2015), 0, 2] += spike_N
    v = np.zeros((t.size, 3))
    v[t < 0.205, 2] = -0.1  # until just after the first touch
    v[t >= 0.34, 2] = 0.08
    w = np.zeros((t.size, 3))
    w[t >= 0.34, 1] = spin_out
    return t, F, v, w


def test_energy_restitution_and_spin_after_the_impact() -> None:
    """e_E = sqrt(KE_out / KE_in) with the spin's energy 1/2 I w^2 counted; the spin after
    is the mean over 0.1-0.4 s after lift-off; the normal metric applies while the spin
    takes at most 10 % of the outgoing energy."""
    t, F, v, w = _impact(spin_out=0.2)
    I_W = np.diag([0.5, 0.5, 0.5])
    ev = detect_contacts(t, F)
    b = beyond_normal(t, F, v, w, ev, np.array([0, 0, 1.0]), 12.0, I_W, 0.6)
    ke_in, ke_out, ke_rot = 0.5 * 12 * 0.01, 0.5 * 12 * 0.08**2, 0.5 * 0.5 * 0.04
    assert b.ke_in_trans_J == pytest.approx(ke_in) and b.ke_out_rot_J == pytest.approx(ke_rot)
    assert b.energy_restitution == pytest.approx(math.sqrt((ke_out + ke_rot) / ke_in))
    assert b.omega_after_rad_s == pytest.approx((0.0, 0.2, 0.0))
    assert ke_rot / (ke_out + ke_rot) < 0.3 and ke_rot / (ke_out + ke_rot) > 0.1
    assert not b.normal_applies  # 21 % of the energy leaves as spin
    b0 = beyond_normal(t, F, v, 0 * w, ev, np.array([0, 0, 1.0]), 12.0, I_W, 0.6)
    assert b0.normal_applies and b0.energy_restitution == pytest.approx(0.8)


def test_compression_peak_ignores_the_first_touch_spike() -> None:
    """A 40 N, 1.5 ms spike on top of a 30 N half-sine: the raw peak is the spike, the
    compression peak stays within 0.5 % of 30 N."""
    t, F, _, _ = _impact(spike_N=40.0)
    (ev,) = detect_contacts(t, F)
    assert np.linalg.norm(F.sum(axis=1), axis=1).max() > 40.0
    assert compression_peak(t, F.sum(axis=1), ev) == pytest.approx(30.0, rel=0.005)


def test_a_foot_at_the_friction_cone_slips_and_one_inside_sticks() -> None:
    """Foot 1 at |F_t| / F_n = mu slips; at 0.2 < mu it sticks; foot 0 never pushes sideways."""
    for slip, want in ((True, (1,)), (False, ())):
        t, F, v, w = _impact(slip_foot=slip)
        ev = detect_contacts(t, F)
        b = beyond_normal(t, F, v, w, ev, np.array([0, 0, 1.0]), 12.0, np.eye(3), 0.6)
        assert b.feet_slipping == want
        assert b.tangential_normal_ratio == pytest.approx(0.6 if slip else 0.2, rel=1e-3)


def test_inertia_about_the_common_centre_of_mass() -> None:
    """Two point masses 1 kg at z = -0.3 and 2 kg at B: about their CoM (z = -0.1) the
    inertia about x is 1 (0.2)^2 + 2 (0.1)^2 = 0.06, plus the extra diagonal."""
    I = body_inertia_com_B(1.0, np.array([0, 0, -0.3]), np.zeros((3, 3)), 2.0, np.full(3, 0.5))
    np.testing.assert_allclose(np.diag(I), [0.56, 0.56, 0.5], atol=1e-12)
    assert spin_error_pct((0, 0.0959, 0), (0, 0.0794, 0)) == pytest.approx(20.78, abs=0.01)
    assert spin_error_pct((0, 0.004, 0), (0, 0.0, 0)) is None
