"""ASTRO geometry and mass properties: Jacobians, closed forms, agreement with MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.config import Config, with_values
from app.model import astro, mjcf


def _cfg(payload: str = "astro") -> Config:
    return with_values(Config(), {"robot.payload": payload})


@settings(max_examples=40, deadline=None)
@given(
    limb=st.integers(0, 5),
    q=st.lists(st.floats(-2.5, 2.5), min_size=3, max_size=3),
)
def test_limb_jacobian_matches_finite_differences(limb, q):
    """limb_jacobian equals the central finite difference of limb_fk to 1e-7."""
    rob = astro.Astro(Config().robot)
    q = np.asarray(q)
    eps = 1e-6
    num = np.column_stack(
        [
            (rob.limb_fk(limb, q + eps * e) - rob.limb_fk(limb, q - eps * e)) / (2 * eps)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(rob.limb_jacobian(limb, q), num, atol=1e-7)


def test_rest_feet_closed_form():
    """Rest feet lie on a circle at the closed-form height and radius of the planar limb."""
    cfg = Config().robot
    rob = astro.Astro(cfg)
    l0, l1, l2 = cfg.limbs.link_lengths_m
    _, p1, p2 = np.radians(cfg.limbs.posture_deg)
    z = -cfg.body_height_m / 2 - l1 * np.sin(p1) - l2 * np.sin(p1 + p2)
    rho = cfg.body_radius_m + l0 + l1 * np.cos(p1) + l2 * np.cos(p1 + p2)
    feet = rob.rest_feet_B()
    assert feet.shape == (cfg.limbs.count, 3)
    np.testing.assert_allclose(feet[:, 2], z, atol=1e-12)
    np.testing.assert_allclose(np.hypot(feet[:, 0], feet[:, 1]), rho, atol=1e-12)
    assert astro.lowest_point_B(cfg) == pytest.approx(z - cfg.limbs.foot_radius_m)


def test_hip_positions_on_the_rim():
    """Hips sit on the body rim at mid-height, evenly spaced in azimuth."""
    cfg = Config().robot
    rob = astro.Astro(cfg)
    hips = np.array([rob.limb_hip_B(i) for i in range(cfg.limbs.count)])
    np.testing.assert_allclose(np.hypot(hips[:, 0], hips[:, 1]), cfg.body_radius_m)
    np.testing.assert_allclose(hips[:, 2], -cfg.body_height_m / 2)
    angles = np.unwrap(np.arctan2(hips[:, 1], hips[:, 0]))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / cfg.limbs.count)


@pytest.mark.parametrize("payload", ["astro", "probe"])
def test_payload_mass_is_sum_of_parts(payload):
    """Payload mass is the body plus all limb links (astro) or exactly probe_mass_kg (probe)."""
    rob = _cfg(payload).robot
    props = astro.payload_properties(rob)
    if payload == "astro":
        expected = rob.body_mass_kg + rob.limbs.count * sum(rob.limbs.link_masses_kg)
    else:
        expected = rob.probe_mass_kg
    assert props.mass_kg == pytest.approx(expected, rel=1e-14)


def test_payload_inertia_symmetric_positive_and_axisymmetric_com():
    """The inertia is symmetric positive definite and the com lies on z_B below the body top."""
    props = astro.payload_properties(Config().robot)
    np.testing.assert_allclose(props.inertia_com, props.inertia_com.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(props.inertia_com) > 0)
    np.testing.assert_allclose(props.com_B[:2], 0.0, atol=1e-12)
    assert props.com_B[2] < 0


def _mujoco_payload(model: mujoco.MjModel, data: mujoco.MjData) -> astro.PayloadProperties:
    """Mass, com in B and inertia about the com in B of the astro_base subtree (mj_crb)."""
    b = model.body("astro_base").id
    root = model.body_rootid[b]
    crb = data.crb[b]
    mass = crb[9]
    offset = crb[6:9] / mass  # subtree com relative to the tree root's com, in W
    i6 = crb[:6]
    i_pt = np.array([[i6[0], i6[3], i6[4]], [i6[3], i6[1], i6[5]], [i6[4], i6[5], i6[2]]])
    i_com_W = i_pt - mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    rot = data.xmat[b].reshape(3, 3)
    com_W = data.subtree_com[root] + offset
    np.testing.assert_allclose(com_W, data.subtree_com[b], atol=1e-12)
    return astro.PayloadProperties(mass, rot.T @ (com_W - data.xpos[b]), rot.T @ i_com_W @ rot)


@pytest.mark.parametrize("payload", ["astro", "probe"])
@pytest.mark.parametrize("world", ["testbed", "reference"])
def test_payload_properties_match_mujoco(payload, world):
    """Analytical mass, com and inertia equal MuJoCo's composite inertia of the subtree to 1e-9."""
    cfg = _cfg(payload)
    if world == "testbed":
        model = mjcf.testbed_model(cfg)
    else:
        model = mjcf.reference_model(cfg, 0.0, np.zeros(3))
    data = mujoco.MjData(model)
    if world == "reference":  # tilt the free robot so the frames are not trivially aligned
        data.qpos[3:7] = [np.cos(0.3), np.sin(0.3) * 0.6, 0.0, np.sin(0.3) * 0.8]
    mujoco.mj_forward(model, data)
    got = _mujoco_payload(model, data)
    want = astro.payload_properties(cfg.robot)
    assert got.mass_kg == pytest.approx(want.mass_kg, abs=1e-9)
    np.testing.assert_allclose(got.com_B, want.com_B, atol=1e-9)
    np.testing.assert_allclose(got.inertia_com, want.inertia_com, atol=1e-9)


@given(st.lists(st.floats(-1.5, 1.5), min_size=18, max_size=18))
def test_posture_com_shift_matches_the_parts(q):
    """The vectorized com shift of a posture equals the com of the rigid parts at that
    posture minus the rest posture's (parallel-axis combine)."""
    cfg = Config().robot
    rob = astro.Astro(cfg)
    want = astro.combine(rob.parts(np.array(q))).com_B - astro.combine(rob.parts()).com_B
    np.testing.assert_allclose(astro.posture_com_shift_B(cfg, np.array(q)), want, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.lists(st.floats(-1.5, 1.5), min_size=18, max_size=18), min_size=1, max_size=4),
    st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
)
def test_kept_limb_statics_equal_fresh_ones(postures, g_B):
    """One LimbStatics reused over a sequence of postures (a controller's, through a plan)
    gives each posture's sag and com shift bit for bit as the module functions do fresh,
    and its com shift matches the rigid parts (so its kept rest moment is the rest's)."""
    cfg = Config().robot
    kept = astro.LimbStatics(cfg)
    rob = astro.Astro(cfg)
    g = np.array(g_B)
    for q in map(np.array, postures):
        sag = kept.sagged_rad(q, g)
        assert np.array_equal(sag, astro.sagged_posture_rad(cfg, q, g))
        assert np.array_equal(kept.com_shift_B(sag), astro.posture_com_shift_B(cfg, sag))
        want = astro.combine(rob.parts(sag)).com_B - astro.combine(rob.parts()).com_B
        np.testing.assert_allclose(kept.com_shift_B(sag), want, atol=1e-12)
